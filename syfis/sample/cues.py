"""Landmark cues of the ablation world: at a move the motion category alone does not settle, an object or room
seen toward the target and not toward the other candidates.

A move is *motion-ambiguous* when another candidate falls in the target's move category
(:func:`syfis.sample.instructions.move_category`). Cues are judged in the candidates' pointId views, as the
ablation world's features describe them: by their *sector*, the middle 30° of the image's 75°
(``SECTOR_HALF_PX`` either side of its centre), which no neighbouring view's sector shares — the
same-category rival of a target is a neighbouring view more often than not. An object class weighs the share
of the sector its boxes cover (:func:`sector_weights`); it is a cue when it weighs at least
``MIN_OBJECT_AREA`` in the target's view and ``OBJECT_MARGIN`` more than in any other candidate's view. A
room type is a cue when at least ``MIN_ROOM_SHARE`` of the target view's rays end in it
(:mod:`syfis.sample.view_rooms`), ``ROOM_MARGIN`` more than in any other candidate's view, and it is not the
camera's own room. The margins are what a perfect detector on the features tells apart through their noise
(σ 0.03 along any direction in the ablation world, so a difference of scores has σ 0.04; room scores are
``room_weight`` · share).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from syfis.sample.camera import FOCAL, HEIGHT, WIDTH
from syfis.world import geometry
from syfis.world.graph import Candidate

SECTOR_HALF_PX = FOCAL * math.tan(geometry.VIEW_STEP / 2)  # 111 px: ±15° about the image centre

MIN_OBJECT_AREA = 0.08  # of the sector
OBJECT_MARGIN = 0.06
MIN_ROOM_SHARE = 0.4
ROOM_MARGIN = 0.2
# ceiling lights and flat rugs; doors stand in every doorway; the flight and its railing are "the stairs"
NOT_CUES = frozenset({"light", "rug", "door", "stair", "railing"})


@dataclass(frozen=True, order=True)
class Cue:
    """A landmark an instruction names: ``kind`` "object" (a REVERIE-style class) or "room" (a room type)."""

    kind: str
    name: str


@dataclass(frozen=True)
class ViewEvidence:
    """What each view of a house's viewpoints shows: object box areas and room shares."""

    objects: dict[str, list[dict[str, float]]]  # viewpoint -> per view {class: sector weight}
    rooms: dict[str, list[dict[str, float]]]  # viewpoint -> per view {room type: share of rays}


def sector_weights(annotation: dict[str, dict]) -> list[dict[str, float]]:
    """Per view (0–35) ``{class: Σ area of its boxes inside the view's sector / the sector's area}`` from
    one viewpoint's REVERIE records (boxes of one class add up, capped at 1)."""
    lo, hi = WIDTH / 2 - SECTOR_HALF_PX, WIDTH / 2 + SECTOR_HALF_PX
    band = (hi - lo) * HEIGHT
    out: list[dict[str, float]] = [{} for _ in range(geometry.NUM_VIEWS)]
    for rec in annotation.values():
        for ix, (x, _, w, h) in zip(rec["visible_pos"], rec["bbox2d"], strict=True):
            inside = max(0.0, min(x + w, hi) - max(x, lo)) * h / band
            if inside > 0:
                out[ix][rec["name"]] = min(1.0, out[ix].get(rec["name"], 0.0) + inside)
    return out


def is_ambiguous(categories: list[str], target: int) -> bool:
    """True when another candidate shares the target's move category."""
    return categories.count(categories[target]) > 1


def move_cues(
    evidence: ViewEvidence, viewpoint: str, cands: list[Candidate], target: int, own_room: str
) -> list[Cue]:
    """The cues that single out candidate ``target`` among all ``cands`` at ``viewpoint``, sorted."""
    views = [c.point_id for c in cands]
    tv = views[target]
    others = [v for i, v in enumerate(views) if i != target]
    if tv in others:  # two candidates behind one view: nothing in the features tells them apart
        return []
    objs, rooms = evidence.objects[viewpoint], evidence.rooms[viewpoint]
    cues = [
        Cue("object", name)
        for name, area in objs[tv].items()
        if name not in NOT_CUES
        and area >= MIN_OBJECT_AREA
        and all(area - objs[v].get(name, 0.0) >= OBJECT_MARGIN for v in others)
    ]
    cues += [
        Cue("room", kind)
        for kind, share in rooms[tv].items()
        if kind != own_room
        and share >= MIN_ROOM_SHARE
        and all(share - rooms[v].get(kind, 0.0) >= ROOM_MARGIN for v in others)
    ]
    return sorted(cues)
