"""Nameability: how often people name a landmark when it is in view (docs/landmarks.md "Nameability").

Learned from R2R **train** only: for each instruction and each canonical label L in a target view of the
instruction's path (the view towards the next viewpoint at every move, the agent's view at STOP), L is
*in view* once; it is *named* when L's head noun is among the instruction's words (plural s folded, the
match rule of ``syfis eval-landmarks``). nameability(L) = (named + k·p₀) / (in view + k): the rate shrunk
towards the pooled rate p₀ = Σ named / Σ in view with strength k (:data:`PRIOR_STRENGTH`), so a label
seen twice says little. A label never seen gets p₀ (``Nameability.default``).

``syfis vocab nameability`` derives ``vocab/landmark_nameability.json`` with these functions.
"""

from __future__ import annotations

import json
import re
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from syfis.errors import DataError
from syfis.io.resources import read_vocab_json, vocab_dir
from syfis.landmarks.agreement import fold, head_noun
from syfis.world.graph import NavGraph, agent_views

NAMEABILITY_FILE = "landmark_nameability.json"
SCHEMA = "syfis.landmark_nameability/1"
PRIOR_STRENGTH = 20.0
_WORD = re.compile(r"[a-z]+")


def instruction_words(text: str) -> frozenset[str]:
    """The plural-folded words of an instruction."""
    return frozenset(fold(w) for w in _WORD.findall(text.lower()))


def target_views(graph: NavGraph, path: Sequence[str], heading: float) -> list[tuple[str, int]]:
    """(viewpoint, view index) of the target view of every step of a path, STOP included."""
    views = agent_views(graph, list(path), heading)
    return [(vp, views[min(s + 1, len(path) - 1)]) for s, vp in enumerate(path)]


def count_named(samples: Iterable[tuple[Iterable[str], frozenset[str]]]) -> tuple[Counter, Counter]:
    """(in view, named) per label over (labels in the target views of a path, words of one instruction)."""
    in_view: Counter = Counter()
    named: Counter = Counter()
    for labels, words in samples:
        for label in set(labels):
            in_view[label] += 1
            named[label] += head_noun(label) in words
    return in_view, named


def nameability_table(in_view: Mapping[str, int], named: Mapping[str, int],
                      strength: float = PRIOR_STRENGTH) -> dict:
    """The file's content: the pooled rate and, per label, counts and the shrunk rate (6 decimals)."""
    total = sum(in_view.values())
    pooled = sum(named.values()) / total if total else 0.0
    labels = {label: {"in_view": n, "named": named.get(label, 0),
                      "nameability": round((named.get(label, 0) + strength * pooled) / (n + strength), 6)}
              for label, n in sorted(in_view.items())}
    return {"default": round(pooled, 6), "prior_strength": strength, "labels": labels}


@dataclass(frozen=True)
class Nameability(Mapping[str, float]):
    """label → nameability; a label the file does not hold reads as ``default`` (``n[label]`` and
    ``n.get(label)`` both give it), while ``in`` and iteration see only the labels the file holds."""

    rates: Mapping[str, float]
    default: float
    source: str = ""

    def __getitem__(self, label: str) -> float:
        return self.rates.get(label, self.default)

    def __contains__(self, label: object) -> bool:
        return label in self.rates

    def __iter__(self) -> Iterator[str]:
        return iter(self.rates)

    def __len__(self) -> int:
        return len(self.rates)


def load_nameability(path: str | Path | None = None) -> Nameability:
    """The nameability prior at ``path`` (default: the committed ``vocab/landmark_nameability.json``)."""
    path, data = read_vocab_json(path, NAMEABILITY_FILE, "nameability prior",
                                 "rebuild it with `syfis vocab nameability --data-dir DIR`")
    if not isinstance(data, dict) or data.get("schema") != SCHEMA or not isinstance(data.get("labels"), dict):
        raise DataError(path, "", f"not a nameability prior (expected \"schema\": {SCHEMA!r} and 'labels')",
                        "rebuild it with `syfis vocab nameability --data-dir DIR`")
    values: dict[str, float] = {}
    for label, entry in data["labels"].items():
        value = entry.get("nameability") if isinstance(entry, dict) else None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
            raise DataError(path, f"label {label!r}",
                            f"nameability must be a number in [0, 1], got {value!r}")
        values[label] = float(value)
    return Nameability(values, float(data.get("default", 0.0)), str(path))


def samples_of(episodes: Iterable, graph_of: Callable[[str], NavGraph | None],
               labels_at: Callable[[str, str, int], Iterable[str]]
               ) -> Iterator[tuple[set[str], frozenset[str]]]:
    """(canonical labels in the path's target views, words) per instruction; ``labels_at(scan, vp, ix)``."""
    for ep in episodes:
        graph = graph_of(ep.scan)
        if graph is None:
            continue
        labels: set[str] = set()
        for vp, ix in target_views(graph, ep.path, ep.heading):
            labels.update(labels_at(ep.scan, vp, ix))
        for text in ep.instructions:
            yield labels, instruction_words(text)


def derive_nameability(instructions: Path, graphs, annotations: Path, canonical: Path | None = None,
                       strength: float = PRIOR_STRENGTH) -> tuple[dict, int]:
    """The nameability file's content from an R2R-schema file, its graphs and REVERIE annotations
    (labels canonicalised; a viewpoint without annotations shows nothing), and the paths read."""
    from syfis.landmarks.annotations import AnnotationsDetector, file_digest
    from syfis.landmarks.canonical import CANONICAL_FILE, load_canonical
    from syfis.world.episodes import read_episodes

    canon_path = Path(canonical) if canonical is not None else vocab_dir() / CANONICAL_FILE
    canon = load_canonical(canon_path)
    episodes = [ep for ep in read_episodes(instructions, require_path=True) if ep.scan in graphs]
    detector = AnnotationsDetector(annotations)
    cache: dict[tuple[str, str], dict[int, list[str]]] = {}

    def labels_at(scan: str, vp: str, ix: int) -> list[str]:
        if (scan, vp) not in cache:
            views = detector.detect_viewpoint(scan, vp) or {}
            cache[scan, vp] = {i: [c for c in map(canon.canonical, labels) if c] for i, (labels, _) in
                               views.items()}
        return cache[scan, vp].get(ix, [])

    in_view, named = count_named(samples_of(episodes, lambda scan: graphs[scan], labels_at))
    table = nameability_table(in_view, named, strength)
    table["source"] = {"file": Path(instructions).name, "sha256": file_digest(Path(instructions)),
                       "paths": len(episodes), "instructions": sum(len(ep.instructions) for ep in episodes),
                       "annotated_viewpoints_read": sum(1 for v in cache.values() if v),
                       "canonical": {"file": canon_path.name, "sha256": file_digest(canon_path)}}
    return table, len(episodes)


def format_nameability(table: dict) -> str:
    """The file's text: stable key order, one label per line (diffs stay readable)."""
    head = {"schema": SCHEMA, "about": "P(an R2R train instruction names the label | the label is in a "
            "target view of its path), shrunk to the pooled rate; syfis.landmarks.salience, made by "
            "`syfis vocab nameability`.", "source": table["source"], "default": table["default"],
            "prior_strength": table["prior_strength"]}
    lines = ["{"] + [f"  {json.dumps(k)}: {json.dumps(v, sort_keys=True)}," for k, v in head.items()]
    lines.append('  "labels": {')
    items = list(table["labels"].items())
    lines += [f"    {json.dumps(k)}: {json.dumps(v, sort_keys=True)}" + ("," if i < len(items) - 1 else "")
              for i, (k, v) in enumerate(items)]
    return "\n".join([*lines, "  }", "}", ""])
