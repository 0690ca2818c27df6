"""The landmark ceiling of a sample world: how many moves the motion category, a perfect landmark detector
on the features, or both together can decide (issue 18, ``docs/sample_world.md``).

Every (instruction, move) of a split is a case: the move's candidates with their move categories
(:func:`syfis.motion.rules.category_from_angles`, the ``paper`` rule of ``syfis build``), the target,
and — when the sub-instruction covering the move names a landmark (``Instruction.named``) — a
*perfect detector's* score per candidate: the dot product of the candidate's view feature (its pointId
view, what the agent reads) with the named class's or room type's seeded vector (the features' own
recipe, :mod:`syfis.sample.features`). Shares over the cases:

- ``motion``: the target's category is no other candidate's;
- ``detector``: a landmark is named and the target scores highest of all candidates (``chance``:
  1 / number of candidates);
- ``both``: ``motion``, or a landmark is named and the target scores highest among the candidates of
  its category (``both_chance``: 1 where motion decides, else 1 / candidates of that category);
- over the motion-ambiguous cases: the share naming a landmark, the share the detector decides among
  the same-category candidates, and the share with a *distinctive* object at all (an annotated class
  seen in the target's pointId view and in no other candidate's, ``reverie_bbox/``), named or not.

The instructions are regenerated from the world's recorded config and checked against its R2R file,
so the landmarks are exactly those the words name.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from syfis.errors import SyfisError
from syfis.motion.rules import MotionRule, category_from_angles
from syfis.sample.cues import Cue
from syfis.world.graph import agent_views


@dataclass(frozen=True)
class MoveCase:
    """One move as the agent faces it: candidate categories, the target, and the detector's scores of
    the named landmark per candidate (None when the instruction names none for this move)."""

    categories: Sequence[str]
    target: int
    scores: Sequence[float] | None = None
    distinctive: bool = False  # some annotated object class is seen toward the target only


def _top(scores: Sequence[float], among: Sequence[int], target: int) -> bool:
    """The target scores strictly higher than every other candidate in ``among``."""
    return all(scores[target] > scores[i] for i in among if i != target)


def ceiling_shares(cases: Iterable[MoveCase]) -> dict[str, float | int]:
    """The shares of :mod:`syfis.sample.ceiling` over ``cases`` (see the module doc)."""
    n = motion = detector = both = named = 0
    chance = both_chance = 0.0
    ambiguous = ambiguous_named = ambiguous_decided = ambiguous_distinctive = 0
    named_chance = named_detector = 0.0
    for c in cases:
        cats = list(c.categories)
        k = len(cats)
        same = [i for i, cat in enumerate(cats) if cat == cats[c.target]]
        decided_by_motion = len(same) == 1
        n += 1
        motion += decided_by_motion
        chance += 1.0 / k
        both_chance += 1.0 if decided_by_motion else 1.0 / len(same)
        top_all = c.scores is not None and _top(c.scores, range(k), c.target)
        top_same = c.scores is not None and _top(c.scores, same, c.target)
        detector += top_all
        both += decided_by_motion or top_same
        if c.scores is not None:
            named += 1
            named_detector += top_all
            named_chance += 1.0 / k
        if not decided_by_motion:
            ambiguous += 1
            ambiguous_named += c.scores is not None
            ambiguous_decided += top_same
            ambiguous_distinctive += c.distinctive
    if n == 0:
        raise SyfisError("no moves to measure: the split has no episodes with moves")

    def share(a: float, b: int) -> float:
        return round(a / b, 4) if b else 0.0

    return {
        "moves": n,
        "motion": share(motion, n),
        "detector": share(detector, n),
        "chance": share(chance, n),
        "both": share(both, n),
        "both_chance": share(both_chance, n),
        "named": share(named, n),
        "detector_when_named": share(named_detector, named),
        "chance_when_named": share(named_chance, named),
        "ambiguous": share(ambiguous, n),
        "ambiguous_named": share(ambiguous_named, ambiguous),
        "ambiguous_decided": share(ambiguous_decided, ambiguous),
        "ambiguous_distinctive": share(ambiguous_distinctive, ambiguous),
    }


def move_chunk(chunks: Sequence[tuple[int, int]], move: int) -> int | None:
    """The sub-instruction whose FG-R2R chunk (1-based inclusive path range) covers move ``move``
    (path[move] → path[move + 1]); a chunk [a, b] covers moves a − 1 … b − 2."""
    for i, (a, b) in enumerate(chunks):
        if a - 1 <= move <= b - 2:
            return i
    return None


def world_cases(root: str | Path, split: str, rule: MotionRule | None = None) -> Iterator[MoveCase]:
    """The cases of one split of a sample world built with features (``--features``)."""
    from syfis.data.datadir import DataDir
    from syfis.features.stores import open_features
    from syfis.sample.annotations import house_annotations
    from syfis.sample.episodes import path_instructions
    from syfis.sample.features import unit_vector
    from syfis.sample.house import generate_house
    from syfis.sample.presets import world_preset
    from syfis.sample.world import MARKER, house_evidence

    root = Path(root)
    rule = rule or MotionRule()
    try:
        cfg = json.loads((root / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise SyfisError(
            f"{root / MARKER}: not a sample world ({e}); build one with python -m syfis.sample"
        ) from e
    feature_file = root / "features" / "sample_features.h5"
    if not feature_file.is_file():
        raise SyfisError(f"{feature_file} is missing: build the world with --features")
    data = DataDir.open(root)
    features = open_features(feature_file)
    seed = cfg["seed"]
    preset = world_preset(cfg.get("preset", "default"))
    n_houses = cfg["num_train_houses"] + cfg["num_unseen_houses"] + cfg["num_test_houses"]
    records = json.loads(data.r2r_file(split).read_text(encoding="utf-8"))
    wanted = {r["scan"] for r in records}
    houses = {}
    for i in range(n_houses):
        house = generate_house(seed, i, preset.one_edge_per_view)
        if house.scan in wanted:
            houses[house.scan] = house
    vectors: dict[Cue, np.ndarray] = {}
    evidence = {}
    for rec in records:
        house, graph = houses[rec["scan"]], data.graphs()[rec["scan"]]
        if preset.landmark_moves and house.scan not in evidence:
            evidence[house.scan] = house_evidence(house, house_annotations(house, preset.annotation_range))
        path = rec["path"]
        instructions = path_instructions(
            house, graph, path, rec["heading"], rec["path_id"], seed, evidence.get(house.scan)
        )
        if [ins.text for ins in instructions] != rec["instructions"]:
            raise SyfisError(
                f"{data.r2r_file(split)}: path {rec['path_id']}'s instructions differ from the generator's; "
                "the world was built by another syfis version: rebuild it"
            )
        views = agent_views(graph, path, rec["heading"])
        moves = []
        for k in range(len(path) - 1):
            cands = graph.candidates(path[k])
            cats = [category_from_angles(c.rel_heading(views[k]), c.elevation, rule) for c in cands]
            target = next(i for i, c in enumerate(cands) if c.viewpoint == path[k + 1])
            seen = _classes_per_view(data.annotations_dir / f"{rec['scan']}_{path[k]}.json")
            shown = [seen.get(c.point_id, set()) for c in cands]
            distinctive = any(
                all(name not in shown[i] for i in range(len(cands)) if i != target) for name in shown[target]
            )
            moves.append((cands, cats, target, distinctive))
        for ins in instructions:
            for k, (cands, cats, target, distinctive) in enumerate(moves):
                chunk = move_chunk(ins.chunks, k)
                cue = None if chunk is None else ins.named[chunk]
                scores = None
                if cue is not None:
                    if cue not in vectors:
                        kind = "class" if cue.kind == "object" else "room"
                        vectors[cue] = unit_vector(seed, kind, cue.name, features.dim)
                    feats = features.get(rec["scan"], path[k])
                    scores = [float(feats[c.point_id] @ vectors[cue]) for c in cands]
                yield MoveCase(cats, target, scores, distinctive)


def _classes_per_view(path: Path) -> dict[int, set[str]]:
    """``{view: object classes seen in it}`` from one REVERIE BBox file."""
    out: dict[int, set[str]] = {}
    for objects in json.loads(path.read_text(encoding="utf-8")).values():
        for rec in objects.values():
            for ix in rec["visible_pos"]:
                out.setdefault(ix, set()).add(rec["name"])
    return out


def landmark_ceiling(root: str | Path, splits: Sequence[str] = ("train", "val_unseen")) -> dict[str, dict]:
    """``{split: ceiling_shares}`` of a sample world built with features."""
    return {split: ceiling_shares(world_cases(root, split)) for split in splits}
