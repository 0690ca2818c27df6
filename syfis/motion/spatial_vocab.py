"""Building ``vocab/landmark_spatial.json``: which relations fit each landmark noun, learned from R2R.

For every noun, :func:`syfis.motion.spatial_extract.count_relations` counts the relations R2R train's
motion verbs put before it. A relation is kept for a noun when it is a relation a motion phrase can
end in (:data:`RELATIONS`), was said at least ``min_count`` times and makes at least ``min_share`` of
the noun's counted mentions — parse noise stays below both. A noun named at least ``learn_min``
times fits exactly what R2R says with it; a rarer one also fits what its kind takes (the curation's
``kinds``: room or area, opening, surface, object); every noun fits the object-safe relations its kind
takes (an object: all of :data:`~syfis.motion.spatial.OBJECT_SAFE`). The curation's ``drop`` removes pairs
that no person would say ("walk into the door"), with the reason, listed in the file under ``dropped``.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from syfis.errors import DataError
from syfis.io.atomicfile import write_text_atomic
from syfis.io.hashing import sha256_file
from syfis.motion.phrasing import PREPOSITIONS, TRANSITIVE_VERBS
from syfis.motion.spatial import (
    DEFAULT_KIND,
    KINDS,
    MULTI_WORD,
    OBJECT_SAFE,
    SPATIAL_CURATION_FILE,
    SPATIAL_CURATION_SCHEMA,
    SPATIAL_SCHEMA,
    normalise_relation,
)

# Relations a motion phrase can end in: its prepositions, several-word ones, and transitive verbs.
# "from" only starts a place ("walk from the kitchen"); "up" / "down" name stairs' and halls' moves.
RELATIONS = frozenset(normalise_relation(w) for w in PREPOSITIONS - {"from"}) | frozenset(MULTI_WORD) \
    | TRANSITIVE_VERBS | {"up", "down"}
DEFAULT_MIN_COUNT = 3
DEFAULT_MIN_SHARE = 0.01
DEFAULT_LEARN_MIN = 20


@dataclass(frozen=True)
class SpatialCuration:
    """The hand-made part: nouns and default relations per kind, and dropped (noun, relation) pairs."""

    kind_relations: dict[str, list[str]]
    kind_of: dict[str, str]
    drop: dict[str, dict[str, str]]

    @classmethod
    def read(cls, path: str | Path) -> SpatialCuration:
        from syfis.io.jsonio import read_json

        path = Path(path)
        if not path.is_file():
            raise DataError(path, "", "landmark spatial curation file not found",
                            f"pass --curation FILE, or restore vocab/{SPATIAL_CURATION_FILE}")
        data = read_json(path)
        if not isinstance(data, dict) or data.get("schema") != SPATIAL_CURATION_SCHEMA:
            raise DataError(path, "", f"expected an object with \"schema\": \"{SPATIAL_CURATION_SCHEMA}\"")
        kinds = data.get("kinds")
        if not isinstance(kinds, dict) or sorted(kinds) != sorted(KINDS):
            raise DataError(path, "kinds", f"expected exactly the kinds {', '.join(KINDS)}")
        kind_relations: dict[str, list[str]] = {}
        kind_of: dict[str, str] = {}
        for kind, entry in kinds.items():
            entry = entry if isinstance(entry, dict) else {}
            rels, nouns = entry.get("relations"), entry.get("nouns")
            if not isinstance(rels, list) or not isinstance(nouns, list):
                raise DataError(path, f"kinds.{kind}", "expected {\"relations\": [...], \"nouns\": [...]}")
            unknown = sorted(set(rels) - RELATIONS)
            if unknown:
                raise DataError(path, f"kinds.{kind}.relations", f"not relations a phrase ends in: {unknown}")
            kind_relations[kind] = sorted(set(rels))
            for noun in nouns:
                if noun in kind_of and kind_of[noun] != kind:
                    raise DataError(path, f"kinds.{kind}", f"noun {noun!r} is also of kind {kind_of[noun]!r}")
                kind_of[noun] = kind
        drop = data.get("drop", {})
        reasons_ok = all(isinstance(v, dict) and all(isinstance(r, str) and r for r in v.values())
                         for v in (drop.values() if isinstance(drop, dict) else []))
        if not isinstance(drop, dict) or not reasons_ok:
            raise DataError(path, "drop", "expected a mapping noun -> {relation: reason}")
        return cls(kind_relations, kind_of, {n: dict(v) for n, v in drop.items()})

    def relations_of(self, kind: str) -> frozenset[str]:
        """What a landmark of ``kind`` takes; an object always takes the object-safe relations."""
        extra = OBJECT_SAFE if kind == DEFAULT_KIND else frozenset()
        return frozenset(self.kind_relations[kind]) | extra


def noun_entries(counts: dict[str, Counter], curation: SpatialCuration, stop: set[str], head_stop: set[str],
                 min_count: int, min_share: float, learn_min: int) -> tuple[dict[str, dict], dict[str, dict]]:
    """The file's ``nouns`` (sorted by mentions, then name) and ``dropped`` sections."""
    entries: dict[str, dict] = {}
    dropped: dict[str, dict] = {}
    names = set(counts) | set(curation.kind_of)
    for noun in names:
        words = noun.split()
        if any(w in stop for w in words) or (len(words) == 1 and noun in head_stop):
            continue
        said = Counter({r: c for r, c in counts.get(noun, Counter()).items() if r in RELATIONS})
        mentions = sum(said.values())
        kept = {r for r, c in said.items() if c >= min_count and c >= min_share * mentions}
        drops = curation.drop.get(noun, {})
        for rel in sorted(kept & set(drops)):
            dropped.setdefault(noun, {})[rel] = drops[rel]
        kept -= set(drops)
        kind = curation.kind_of.get(noun) or curation.kind_of.get(words[-1]) or DEFAULT_KIND
        learned = mentions >= learn_min
        takes = curation.relations_of(kind)
        fits = kept | (takes & OBJECT_SAFE if learned else takes)
        fits -= set(drops)
        if fits == curation.relations_of(DEFAULT_KIND) and noun not in curation.kind_of:
            continue  # fits what any object fits: the default says so already
        entries[noun] = {"kind": kind, "mentions": mentions, "learned": learned, "fits": sorted(fits),
                         "said": dict(sorted(((r, c) for r, c in said.items() if r in kept),
                                             key=lambda rc: (-rc[1], rc[0])))}
    order = sorted(entries, key=lambda n: (-entries[n]["mentions"], n))
    return {n: entries[n] for n in order}, dict(sorted(dropped.items()))


def build_spatial_vocab(instruction_file: str | Path, model: str | None, curation: str | Path | None = None,
                        stoplist: str | Path | None = None, head_stoplist: str | Path | None = None,
                        min_count: int = DEFAULT_MIN_COUNT, min_share: float = DEFAULT_MIN_SHARE,
                        learn_min: int = DEFAULT_LEARN_MIN, batch_size: int = 256,
                        on_start: Callable[[int], None] | None = None,
                        progress: Callable[[int], None] | None = None) -> dict:
    """The document of ``vocab/landmark_spatial.json`` from an R2R-schema instruction file."""
    from syfis.io.resources import read_stoplist
    from syfis.motion.extract import load_motion_pipeline
    from syfis.motion.nlp import pipeline_provenance, resolve_spacy_model
    from syfis.motion.phrasebook import default_vocab_dir
    from syfis.motion.spatial_extract import count_relations
    from syfis.motion.vocab import read_instructions

    if min_count < 1 or not 0.0 <= min_share < 1.0 or learn_min < 1:
        raise DataError(instruction_file, "", "--min-count and --learn-min must be at least 1, "
                        "--min-share in [0, 1)")
    vocab = default_vocab_dir()
    curation_path = Path(curation) if curation is not None else vocab / SPATIAL_CURATION_FILE
    stop_path = Path(stoplist) if stoplist is not None else vocab / "landmark_stoplist.txt"
    head_path = Path(head_stoplist) if head_stoplist is not None else vocab / "landmark_head_stoplist.txt"
    corrections = SpatialCuration.read(curation_path)
    stop, head_stop = read_stoplist(stop_path), read_stoplist(head_path)
    path = Path(instruction_file)
    texts = read_instructions(path)
    model = resolve_spacy_model(model)
    nlp = load_motion_pipeline(model)
    if on_start is not None:
        on_start(len(texts))
    counts, done = count_relations(texts, nlp, batch_size=batch_size, progress=progress)
    nouns, dropped = noun_entries(counts, corrections, stop, head_stop, min_count, min_share, learn_min)
    return {
        "schema": SPATIAL_SCHEMA,
        "source": {
            "file": path.name,
            "sha256": sha256_file(path),
            "instructions": done,
            **pipeline_provenance(nlp, model),
            "min_count": min_count,
            "min_share": min_share,
            "learn_min": learn_min,
            "curation": {"file": curation_path.name, "sha256": sha256_file(curation_path)},
            "stoplists": {p.name: sha256_file(p) for p in (stop_path, head_path)},
        },
        "object_safe": sorted(OBJECT_SAFE),
        "kinds": {k: sorted(corrections.relations_of(k)) for k in KINDS},
        "nouns": nouns,
        "dropped": dropped,
    }


def dumps_spatial(doc: dict) -> str:
    """JSON with one noun per line, so rebuilds diff line by line."""
    lines = ["{"]
    keys = list(doc)
    for i, key in enumerate(keys):
        comma = "," if i < len(keys) - 1 else ""
        value = doc[key]
        if key in ("nouns", "dropped", "kinds") and isinstance(value, dict) and value:
            lines.append(f"  {json.dumps(key)}: {{")
            items = list(value.items())
            for j, (name, entry) in enumerate(items):
                inner = "," if j < len(items) - 1 else ""
                lines.append(f"    {json.dumps(name)}: {json.dumps(entry, ensure_ascii=False)}{inner}")
            lines.append("  }" + comma)
        else:
            text = json.dumps(value, ensure_ascii=False, sort_keys=True)
            lines.append(f"  {json.dumps(key)}: {text}{comma}")
    lines.append("}")
    return "\n".join(lines) + "\n"


def write_spatial_vocab(doc: dict, out: str | Path) -> Path:
    return write_text_atomic(dumps_spatial(doc), out)
