"""What each of a viewpoint's 36 views looks into: the room evidence of the ablation world's features.

A view shows the surfaces its rays hit. From the camera, ``RAYS_PER_VIEW`` level rays spread across the
view's own sector (heading 30°·(ix mod 12) ± 12°: the middle 30° that no neighbouring view's middle shares,
as the ablation world's features describe it, :mod:`syfis.sample.cues`) walk outwards until the first wall
crossed outside a door or passage; the region a ray ends in is what that part of the image shows. The level
row ends at the wall; the rows looking down and up meet the floor or ceiling ``ROW_REACH`` metres out (1.5 m
/ tan 30°) unless a wall comes first. The evidence of a view is the share of its rays ending in each room
type, so a hallway view through a kitchen door reads partly "kitchen", and a view at a blank wall reads the
camera's own room. Stair viewpoints (on the flight) look along the stair hall like its floor viewpoints.
"""

from __future__ import annotations

import math

import numpy as np

from syfis.sample.floorplan import CAMERA_HEIGHT
from syfis.sample.house import House, Viewpoint
from syfis.world import geometry

RAYS_PER_VIEW = 5  # 6° apart across the view's 30° sector
RAY_STEP = 0.4  # metres between the points tested along a ray (sight is lost once, so only the end is coarse)
RAY_REACH = 16.0  # longer than any house
ROW_REACH = CAMERA_HEIGHT / math.tan(geometry.VIEW_STEP)  # a ray 30° down meets the floor this far out

_OFFSETS = np.linspace(-0.4, 0.4, RAYS_PER_VIEW) * geometry.VIEW_STEP
_STEPS = np.arange(1, int(RAY_REACH / RAY_STEP) + 1) * RAY_STEP


def ray_ends(house: House, vp: Viewpoint) -> np.ndarray:
    """(12, RAYS_PER_VIEW) distance from the camera to where each level ray meets a wall."""
    headings = np.array([geometry.view_heading(c) for c in range(geometry.VIEWS_PER_ROW)])
    angles = (headings[:, None] + _OFFSETS[None, :]).ravel()  # (12·R,)
    dx, dy = np.sin(angles), np.cos(angles)  # heading 0 along +y, clockwise
    pts = np.stack(
        [vp.x + dx[:, None] * _STEPS[None, :], vp.y + dy[:, None] * _STEPS[None, :]], axis=-1
    ).reshape(-1, 2)
    clear = house.plan.lines_of_sight(vp.floor, (vp.x, vp.y), pts).reshape(len(angles), len(_STEPS))
    # the last clear point before the first blocked one (a ray that is blocked at once ends at the camera)
    first_blocked = np.where(clear.all(axis=1), len(_STEPS), np.argmin(clear, axis=1))
    reach = np.where(first_blocked > 0, _STEPS[np.maximum(first_blocked - 1, 0)], 0.0)
    return reach.reshape(geometry.VIEWS_PER_ROW, RAYS_PER_VIEW)


def view_room_evidence(house: House, vp: Viewpoint) -> list[dict[str, float]]:
    """Per view (0–35): ``{room type: share of the view's rays ending there}``; shares sum to 1."""
    reach = ray_ends(house, vp)  # (12, R)
    rows = np.stack([np.minimum(reach, ROW_REACH), reach, np.minimum(reach, ROW_REACH)])  # (3, 12, R)
    headings = np.array([geometry.view_heading(c) for c in range(geometry.VIEWS_PER_ROW)])
    angles = headings[:, None] + _OFFSETS[None, :]
    xs, ys = vp.x + rows * np.sin(angles), vp.y + rows * np.cos(angles)
    regions = [r for r in house.plan.regions if r.floor == vp.floor]
    rects = np.array([[r.rect.x0, r.rect.y0, r.rect.x1, r.rect.y1] for r in regions])
    x, y = xs.reshape(-1, 1), ys.reshape(-1, 1)
    inside = (rects[:, 0] <= x) & (x <= rects[:, 2]) & (rects[:, 1] <= y) & (y <= rects[:, 3])
    # the first containing region, as FloorPlan.region_at picks it; outside every room: the camera's own
    own = house.region_of(vp).kind
    first, found = inside.argmax(axis=1), inside.any(axis=1)
    kinds = [regions[i].kind if ok else own for i, ok in zip(first, found, strict=True)]
    out: list[dict[str, float]] = []
    for ix in range(geometry.NUM_VIEWS):
        counts: dict[str, float] = {}
        for kind in kinds[ix * RAYS_PER_VIEW : (ix + 1) * RAYS_PER_VIEW]:
            counts[kind] = counts.get(kind, 0.0) + 1.0 / RAYS_PER_VIEW
        out.append(counts)
    return out
