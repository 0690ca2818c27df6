"""Per-view object annotations of a sample house in the REVERIE BBox layout.

For every included viewpoint: the objects within ``RANGE`` metres (floor distance from the camera to
the object's footprint), each with the views it appears in and its 2-D box there. An object counts as
seen when a straight line from the camera reaches its centre or a footprint corner without crossing a
wall (doors and open passages let sight through). Hidden objects closer than ``HIDDEN_RANGE`` are
listed with an empty ``visible_pos``, as about a quarter of REVERIE's are. Stair viewpoints see only the
stair hall.
"""

from __future__ import annotations

import json

import numpy as np

from syfis.sample.camera import project_boxes
from syfis.sample.furniture import SceneObject
from syfis.sample.house import House, Viewpoint

RANGE = 2.5
HIDDEN_RANGE = 1.0  # hidden objects are listed (with no views) only this close
STAIR_KINDS = ("staircase", "landing")


def _sight_points(obj: SceneObject) -> list[tuple[float, float]]:
    x0, y0, x1, y1 = obj.footprint(-0.03)
    return [(obj.center[0], obj.center[1]), (x0, y0), (x0, y1), (x1, y0), (x1, y1)]


class _HouseObjects:
    """The house's objects as arrays, for vectorised range and sight tests."""

    def __init__(self, house: House) -> None:
        self.objects = house.objects
        self.footprints = np.array([o.footprint() for o in house.objects]).reshape(-1, 4)
        self.z = np.array([o.center[2] for o in house.objects])
        self.bottom = np.array([o.center[2] - o.size[2] / 2 for o in house.objects])
        self.top = np.array([o.center[2] + o.size[2] / 2 for o in house.objects])
        self.sight = np.array([_sight_points(o) for o in house.objects]).reshape(-1, 5, 2)
        kinds = [house.plan.region(o.region) for o in house.objects]
        self.in_stair_hall = np.array([r.kind in STAIR_KINDS for r in kinds], dtype=bool)
        # stair-hall objects on the ground floor (the flight, its railing) are seen from both floors
        self.floors = [{r.floor, 1 - r.floor} if r.kind == "staircase" else {r.floor} for r in kinds]


def viewpoint_annotations(
    house: House, vp: Viewpoint, table: _HouseObjects | None = None, reach: float = RANGE
) -> dict[str, dict]:
    """``{objId: {name, visible_pos, bbox2d}}`` for one viewpoint, objects in id order, seen objects
    within ``reach`` metres."""
    t = table or _HouseObjects(house)
    fp = t.footprints
    dx = np.maximum(np.maximum(fp[:, 0] - vp.x, 0.0), vp.x - fp[:, 2])
    dy = np.maximum(np.maximum(fp[:, 1] - vp.y, 0.0), vp.y - fp[:, 3])
    dist = np.hypot(dx, dy)
    # an object around the camera (the door of a doorway sweep) is not something it sees
    around = (
        (fp[:, 0] - 0.15 <= vp.x)
        & (vp.x <= fp[:, 2] + 0.15)
        & (fp[:, 1] - 0.15 <= vp.y)
        & (vp.y <= fp[:, 3] + 0.15)
        & (t.bottom <= vp.z)
        & (vp.z <= t.top)
    )
    near = (dist <= reach) & (np.abs(t.z - vp.z) <= 4.0) & ~around
    if vp.kind == "stair":
        near &= t.in_stair_hall
    listed = np.nonzero(near)[0]
    if vp.kind == "stair":
        seen_mask = np.ones(len(listed), dtype=bool)
    else:
        same_floor = np.array([vp.floor in t.floors[k] for k in listed], dtype=bool)
        pts = t.sight[listed].reshape(-1, 2)
        clear = (
            house.plan.lines_of_sight(vp.floor, (vp.x, vp.y), pts).reshape(-1, 5).any(axis=1)
            if len(pts)
            else np.zeros(0, dtype=bool)
        )
        seen_mask = same_floor & clear
    listed, seen_mask = (
        listed[seen_mask | (dist[listed] <= HIDDEN_RANGE)],
        seen_mask[seen_mask | (dist[listed] <= HIDDEN_RANGE)],
    )
    seen = [t.objects[k] for k, ok in zip(listed, seen_mask, strict=True) if ok]
    boxes = project_boxes(vp.position, [o.center for o in seen], [o.size for o in seen])
    views = {o.oid: found for o, found in zip(seen, boxes, strict=True)}
    out: dict[str, dict] = {}
    for k in listed:
        obj = t.objects[k]
        found = views.get(obj.oid, [])
        out[obj.oid] = {
            "name": obj.name,
            "visible_pos": [ix for ix, _ in found],
            "bbox2d": [list(box) for _, box in found],
        }
    return out


def _quote(text: str) -> str:
    return (
        f'"{text}"'
        if text.isascii() and text.isprintable() and '"' not in text and "\\" not in text
        else json.dumps(text)
    )


def reverie_json(viewpoint: str, objects: dict[str, dict]) -> str:
    """``json.dumps({viewpoint: objects}, indent=2)`` for this fixed schema, without the slow pure-Python
    indenting encoder (a world writes hundreds of these files)."""

    def int_list(values: list[int], pad: str) -> str:
        if not values:
            return "[]"
        inner = ",\n".join(pad + "  " + str(v) for v in values)
        return "[\n" + inner + "\n" + pad + "]"

    if not objects:
        body = "{}"
    else:
        items = []
        for oid, rec in objects.items():
            boxes = rec["bbox2d"]
            if boxes:
                box_text = (
                    "[\n" + ",\n".join("        " + int_list(b, "        ") for b in boxes) + "\n      ]"
                )
            else:
                box_text = "[]"
            items.append(
                f'    "{oid}": {{\n      "name": {_quote(rec["name"])},\n'
                f'      "visible_pos": {int_list(rec["visible_pos"], "      ")},\n'
                f'      "bbox2d": {box_text}\n    }}'
            )
        body = "{\n" + ",\n".join(items) + "\n  }"
    return "{\n  " + json.dumps(viewpoint) + ": " + body + "\n}"


def house_annotations(house: House, reach: float = RANGE) -> dict[str, dict[str, dict]]:
    """Annotations of every included viewpoint: ``{viewpoint: {objId: {...}}}``."""
    table = _HouseObjects(house)
    return {vp.vid: viewpoint_annotations(house, vp, table, reach) for vp in house.viewpoints if vp.included}
