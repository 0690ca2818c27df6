"""Do a build's landmarks match what people name? SyFiS rows against FG-R2R human sub-instructions.

Pure: rows and FG-R2R episodes in, metrics out (``syfis eval-landmarks`` reads and prints; rules in
docs/landmarks.md "Measuring landmarks").

- **Which sub-instruction covers a step.** Step s of a path of n viewpoints is the move s → s+1 (s < n−1)
  or the STOP (s = n−1). A sub-instruction whose chunk is (a, b) (0-based inclusive viewpoints) covers the
  moves a ≤ s < b, the single step a when a = b, and the STOP when b = n−1.
- **Match.** A landmark is named by a sub-instruction when its head noun (its last word) is among the
  sub-instruction's words, a plural s (or es after ch, sh, x, ss) folded on both sides ("chairs" names
  "dining chair", "couches" names "couch").
- **Agreement** of one sub-instruction: at least one row of the steps it covers has a named landmark.
  Over covered = agreed / sub-instructions with ≥ 1 row; over all = agreed / all sub-instructions.
- **Permuted**: the same with the landmarks shuffled across rows (seeded): what words that are not
  grounded in the views score. **Chance**: each row's landmark replaced by a random label of its target
  view (seeded; a row whose target view has no label gets none).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

KINDS = ("stairs", "room", "object", "none")
STAIRS_WORDS = frozenset({"stairs", "stair", "steps", "step", "staircase", "stairway"})
# tiers of `syfis build --landmark-rule default` whose landmark is distinctive (docs/build.md)
DISTINCTIVE_TIERS = frozenset({"stairs", "room", "target", "beside"})


@dataclass(frozen=True)
class Row:
    """What the measure reads of one SyFiS row (columns of the same names; ``tier`` where built)."""

    path_id: str
    step: int
    landmark: str
    target_labels: tuple[str, ...] = ()
    distinctive: tuple[str, ...] = ()
    fallback: bool = False
    tier: str | None = None


@dataclass(frozen=True)
class SubInstruction:
    path_id: str
    instruction: int
    words: frozenset[str]  # plural-folded
    steps: tuple[int, ...]  # the steps it covers


def fold(word: str) -> str:
    """The plural s folded: "chairs" → "chair", "couches" → "couch", "boxes" → "box"; "glass" and short
    words ("bus") kept."""
    word = word.lower()
    if len(word) <= 3 or not word.endswith("s") or word.endswith("ss"):
        return word
    return word[:-2] if word.endswith(("ches", "shes", "xes", "sses")) else word[:-1]


def head_noun(landmark: str) -> str:
    """The head noun of a landmark (its last word, folded); "" for an empty landmark."""
    words = landmark.split()
    return fold(words[-1]) if words else ""


def covered_steps(chunk: tuple[int, int], num_viewpoints: int) -> tuple[int, ...]:
    a, b = chunk
    steps = list(range(a, b)) if b > a else [a]
    if b == num_viewpoints - 1 and b not in steps:
        steps.append(b)
    return tuple(steps)


def sub_instructions(episodes: Iterable) -> list[SubInstruction]:
    """Every aligned human sub-instruction of FG-R2R episodes (``syfis.world.episodes.FgEpisode``)."""
    out = []
    for ep in episodes:
        for j, (subs, chunks) in enumerate(zip(ep.sub_instructions, ep.chunks, strict=True)):
            for words, chunk in zip(subs, chunks, strict=True):
                out.append(SubInstruction(str(ep.path_id), j, frozenset(fold(w) for w in words),
                                          covered_steps(chunk, len(ep.path))))
    return out


def kind_of(row: Row, room_names: frozenset[str]) -> str:
    """stairs, room, object, or none (a motion-only row), from the tier when the build wrote one."""
    if not row.landmark:
        return "none"
    if row.tier is not None:
        if row.tier == "stairs":
            return "stairs"
        if row.tier.startswith("room"):
            return "room"
        return "object"
    if row.landmark in STAIRS_WORDS:
        return "stairs"
    return "room" if row.landmark in room_names else "object"


def is_distinctive(row: Row) -> bool:
    if not row.landmark:
        return False
    if row.tier is not None:
        return row.tier in DISTINCTIVE_TIERS
    return not row.fallback and row.landmark in row.distinctive


def agreement(subs: Sequence[SubInstruction], landmarks: Mapping[tuple[str, int], str]) -> dict:
    """Agreed, covered and all sub-instructions for one landmark per (path_id, step)."""
    covered = agreed = 0
    for sub in subs:
        heads = [head_noun(landmarks[(sub.path_id, s)]) for s in sub.steps if (sub.path_id, s) in landmarks]
        if not heads:
            continue
        covered += 1
        agreed += any(h and h in sub.words for h in heads)
    return {"agreed": agreed, "covered": covered, "all": len(subs),
            "over_covered": agreed / covered if covered else None,
            "over_all": agreed / len(subs) if subs else None}


def kind_precision(rows: Sequence[Row], subs: Sequence[SubInstruction], room_names: frozenset[str]) -> dict:
    """Per kind: of (row, covering sub-instruction) pairs, the share whose sub-instruction names it."""
    covering: dict[tuple[str, int], list[SubInstruction]] = {}
    for sub in subs:
        for s in sub.steps:
            covering.setdefault((sub.path_id, s), []).append(sub)
    pairs: Counter = Counter()
    named: Counter = Counter()
    rows_of: Counter = Counter()
    for row in rows:
        kind = kind_of(row, room_names)
        rows_of[kind] += 1
        head = head_noun(row.landmark)
        for sub in covering.get((row.path_id, row.step), ()):
            pairs[kind] += 1
            named[kind] += bool(head) and head in sub.words
    return {kind: {"rows": rows_of[kind], "pairs": pairs[kind],
                   "precision": named[kind] / pairs[kind] if pairs[kind] else None}
            for kind in KINDS if rows_of[kind]}


def _by_step(rows: Sequence[Row], landmark: Callable[[int, Row], str]) -> dict[tuple[str, int], str]:
    return {(row.path_id, row.step): landmark(i, row) for i, row in enumerate(rows)}


def evaluate(rows: Sequence[Row], subs: Sequence[SubInstruction], steps: int,
             room_names: Iterable[str] = (), seed: int = 0) -> dict:
    """All the metrics of ``syfis eval-landmarks`` (see the module docstring); ``steps``: the split's."""
    rooms = frozenset(room_names)
    rng = np.random.default_rng(seed)
    built = agreement(subs, _by_step(rows, lambda i, r: r.landmark))
    order = rng.permutation(len(rows))
    permuted = agreement(subs, _by_step(rows, lambda i, r: rows[int(order[i])].landmark))
    picks = [int(rng.integers(len(r.target_labels))) if r.target_labels else -1 for r in rows]
    chance = agreement(subs, _by_step(rows, lambda i, r: r.target_labels[picks[i]] if picks[i] >= 0 else ""))
    counts = Counter(r.landmark for r in rows if r.landmark)
    top, top_n = min(counts.items(), key=lambda kv: (-kv[1], kv[0])) if counts else ("", 0)

    def lift(key: str) -> float | None:
        a, b = built[key], permuted[key]
        return None if a is None or b is None else a - b

    return {
        "rows": len(rows), "steps": steps, "coverage": len(rows) / steps if steps else None,
        "sub_instructions": len(subs),
        "agreement": built, "permuted": permuted, "chance_target_label": chance,
        "lift_over_permuted": {"over_covered": lift("over_covered"), "over_all": lift("over_all")},
        "kinds": kind_precision(rows, subs, rooms),
        "distinctive_share": sum(map(is_distinctive, rows)) / len(rows) if rows else None,
        "motion_only_rows": sum(1 for r in rows if not r.landmark),
        "most_frequent_landmark": {"landmark": top, "rows": top_n,
                                   "share": top_n / len(rows) if rows else None},
        "distinct_landmarks": len(counts), "seed": seed,
    }
