"""What stands in each kind of room, and where: axis-aligned boxes placed against walls, in the middle,
in corners or hanging from the ceiling.

Names follow the REVERIE annotation vocabulary: lowercase, ``#`` joining the words of a compound
("coffee#table"). Sizes are metres: ``along`` the wall, ``out`` from it, ``height``.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

from syfis.sample.floorplan import DOOR_WIDTH, FLOOR_HEIGHT, STAIR_RUN, STAIR_WIDTH, FloorPlan, Region


@dataclass(frozen=True)
class Spec:
    name: str
    along: float
    out: float
    height: float
    place: str  # "wall" | "hung" (on a wall at ``z``) | "center" | "corner" | "ceiling"
    z: float = 0.0  # bottom of the box above the floor, for hung and ceiling objects
    optional: bool = False


def _s(
    name: str,
    along: float,
    out: float,
    height: float,
    place: str = "wall",
    z: float = 0.0,
    optional: bool = False,
) -> Spec:
    return Spec(name, along, out, height, place, z, optional)


CATALOGUE: dict[str, tuple[Spec, ...]] = {
    "kitchen": (
        _s("refrigerator", 0.8, 0.7, 1.8),
        _s("oven", 0.7, 0.6, 0.9),
        _s("sink", 0.8, 0.6, 0.9),
        _s("kitchen#cabinet", 1.4, 0.6, 0.9),
        _s("microwave", 0.5, 0.4, 0.3, "hung", 1.5),
        _s("dishwasher", 0.6, 0.6, 0.85, optional=True),
        _s("kitchen#island", 1.5, 0.8, 0.9, "center"),
        _s("stool", 0.4, 0.4, 0.7, "center", optional=True),
        _s("trash#can", 0.35, 0.35, 0.6, "corner"),
    ),
    "living room": (
        _s("sofa", 2.0, 0.9, 0.85),
        _s("tv", 1.2, 0.1, 0.7, "hung", 1.0),
        _s("fireplace", 1.4, 0.5, 1.1),
        _s("coffee#table", 1.1, 0.6, 0.45, "center"),
        _s("armchair", 0.8, 0.8, 0.9),
        _s("lamp", 0.4, 0.4, 1.5, "corner"),
        _s("plant", 0.5, 0.5, 1.0, "corner", optional=True),
        _s("painting", 1.0, 0.05, 0.7, "hung", 1.4),
        _s("rug", 2.0, 1.4, 0.02, "center", optional=True),
    ),
    "bedroom": (
        _s("bed", 1.6, 2.0, 0.6),
        _s("nightstand", 0.5, 0.4, 0.55),
        _s("table#lamp", 0.3, 0.3, 0.45, "hung", 0.55),
        _s("wardrobe", 1.2, 0.6, 2.0),
        _s("dresser", 1.2, 0.5, 0.9, optional=True),
        _s("mirror", 0.6, 0.05, 0.9, "hung", 1.2),
        _s("painting", 0.9, 0.05, 0.6, "hung", 1.4, optional=True),
        _s("curtain", 1.4, 0.1, 2.0, "hung", 0.4),
    ),
    "bathroom": (
        _s("toilet", 0.45, 0.7, 0.8),
        _s("shower", 0.9, 0.9, 2.0, "corner"),
        _s("sink", 0.6, 0.5, 0.9),
        _s("mirror", 0.6, 0.05, 0.8, "hung", 1.3),
        _s("bathtub", 1.7, 0.8, 0.6, optional=True),
        _s("towel", 0.5, 0.05, 0.8, "hung", 0.9),
        _s("bath#cabinet", 0.6, 0.3, 0.7, "hung", 1.2, optional=True),
    ),
    "dining room": (
        _s("dining#table", 1.8, 1.0, 0.75, "center"),
        _s("dining#chair", 0.45, 0.45, 0.95, "center"),
        _s("dining#chair", 0.45, 0.45, 0.95, "center"),
        _s("chandelier", 0.8, 0.8, 0.6, "ceiling"),
        _s("painting", 1.2, 0.05, 0.8, "hung", 1.4),
        _s("plant", 0.5, 0.5, 1.1, "corner", optional=True),
        _s("cabinet", 1.4, 0.5, 0.9),
    ),
    "office": (
        _s("desk", 1.4, 0.7, 0.75),
        _s("desk#chair", 0.6, 0.6, 1.0, "center"),
        _s("monitor", 0.6, 0.2, 0.4, "hung", 0.8),
        _s("bookshelf", 1.0, 0.35, 1.9),
        _s("lamp", 0.35, 0.35, 1.5, "corner", optional=True),
        _s("file#cabinet", 0.5, 0.6, 0.7, optional=True),
        _s("plant", 0.45, 0.45, 0.9, "corner"),
    ),
    "laundry room": (
        _s("washing#machine", 0.6, 0.6, 0.85),
        _s("clothes#dryer", 0.6, 0.6, 0.85),
        _s("shelf", 1.2, 0.35, 1.8),
        _s("sink", 0.6, 0.5, 0.9, optional=True),
        _s("basket", 0.5, 0.4, 0.45, "corner"),
    ),
    "family room": (
        _s("couch", 2.0, 0.9, 0.85),
        _s("tv", 1.1, 0.1, 0.65, "hung", 1.0),
        _s("armchair", 0.8, 0.8, 0.9),
        _s("bookshelf", 1.0, 0.35, 1.9),
        _s("piano", 1.5, 0.6, 1.2, optional=True),
        _s("rug", 1.8, 1.2, 0.02, "center", optional=True),
        _s("lamp", 0.4, 0.4, 1.5, "corner"),
    ),
    "hallway": (
        _s("painting", 0.9, 0.05, 0.6, "hung", 1.4),
        _s("plant", 0.5, 0.5, 1.0, "corner"),
        _s("bench", 1.2, 0.4, 0.45, optional=True),
        _s("coat#rack", 0.5, 0.4, 1.8, "corner", optional=True),
        _s("light", 0.4, 0.4, 0.15, "ceiling"),
        _s("mirror", 0.6, 0.05, 0.9, "hung", 1.2, optional=True),
        _s("window", 1.0, 0.1, 1.2, "hung", 0.9),
    ),
}
STAIR_HALL_EXTRAS = (_s("plant", 0.5, 0.5, 1.0, "corner"), _s("painting", 0.9, 0.05, 0.6, "hung", 1.4))


@dataclass(frozen=True)
class SceneObject:
    """An annotated object: an axis-aligned box. ``center`` and ``size`` are world metres (x, y, z)."""

    oid: str
    name: str
    region: int
    center: tuple[float, float, float]
    size: tuple[float, float, float]

    def footprint(self, margin: float = 0.0) -> tuple[float, float, float, float]:
        (cx, cy, _), (sx, sy, _) = self.center, self.size
        return (cx - sx / 2 - margin, cy - sy / 2 - margin, cx + sx / 2 + margin, cy + sy / 2 + margin)

    def corners(self) -> list[tuple[float, float, float]]:
        (cx, cy, cz), (sx, sy, sz) = self.center, self.size
        return [
            (cx + i * sx / 2, cy + j * sy / 2, cz + k * sz / 2)
            for i in (-1, 1)
            for j in (-1, 1)
            for k in (-1, 1)
        ]


def _overlap(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


class Furnisher:
    """Places the objects of one house, keeping doorways and the staircase clear."""

    def __init__(self, plan: FloorPlan, rng: random.Random) -> None:
        self.plan = plan
        self.rng = rng
        self.objects: list[SceneObject] = []
        self._floor_boxes: dict[int, list[tuple[float, float, float, float]]] = {}
        self._hung: dict[tuple[int, str, float], list[tuple[float, float]]] = {}

    def _add(
        self, name: str, region: Region, center: tuple[float, float, float], size: tuple[float, float, float]
    ) -> SceneObject:
        obj = SceneObject(
            str(len(self.objects)),
            name,
            region.rid,
            tuple(round(v, 3) for v in center),
            tuple(round(v, 3) for v in size),
        )
        self.objects.append(obj)
        return obj

    def keep_clear(self, region: Region, box: tuple[float, float, float, float]) -> None:
        self._floor_boxes.setdefault(region.floor, []).append(box)

    def _free(self, floor: int, box: tuple[float, float, float, float]) -> bool:
        return not any(_overlap(box, other) for other in self._floor_boxes.get(floor, []))

    def furnish(
        self, region: Region, specs: tuple[Spec, ...], area: tuple[float, float, float, float] | None = None
    ) -> None:
        for spec in specs:
            if spec.optional and self.rng.random() < 0.4:
                continue
            for _ in range(40):
                if self._try_place(region, spec, area):
                    break

    def _try_place(self, region: Region, spec: Spec, area: tuple[float, float, float, float] | None) -> bool:
        r = region.rect
        x0, y0, x1, y1 = area or (r.x0, r.y0, r.x1, r.y1)
        base = region.floor * FLOOR_HEIGHT
        rng = self.rng
        if spec.place == "ceiling":
            cx, cy = (x0 + x1) / 2 + rng.uniform(-0.5, 0.5), (y0 + y1) / 2 + rng.uniform(-0.3, 0.3)
            z = FLOOR_HEIGHT - 0.1 - spec.height
            self._add(
                spec.name, region, (cx, cy, base + z + spec.height / 2), (spec.along, spec.out, spec.height)
            )
            return True
        if spec.place == "center":
            sx, sy = (spec.along, spec.out) if rng.random() < 0.5 else (spec.out, spec.along)
            if x1 - x0 < sx + 1.4 or y1 - y0 < sy + 1.4:
                return False
            cx = rng.uniform(x0 + sx / 2 + 0.7, x1 - sx / 2 - 0.7)
            cy = rng.uniform(y0 + sy / 2 + 0.7, y1 - sy / 2 - 0.7)
            box = (cx - sx / 2, cy - sy / 2, cx + sx / 2, cy + sy / 2)
            if not self._free(region.floor, box):
                return False
            self.keep_clear(region, box)
            self._add(spec.name, region, (cx, cy, base + spec.height / 2), (sx, sy, spec.height))
            return True
        if spec.place == "corner":
            cx = x0 + spec.along / 2 + 0.05 if rng.random() < 0.5 else x1 - spec.along / 2 - 0.05
            cy = y0 + spec.out / 2 + 0.05 if rng.random() < 0.5 else y1 - spec.out / 2 - 0.05
            box = (cx - spec.along / 2, cy - spec.out / 2, cx + spec.along / 2, cy + spec.out / 2)
            if not self._free(region.floor, box):
                return False
            self.keep_clear(region, box)
            self._add(
                spec.name, region, (cx, cy, base + spec.height / 2), (spec.along, spec.out, spec.height)
            )
            return True
        # against a wall: pick a wall, a position along it, and check doorways / other objects
        wall = rng.choice(("south", "north", "west", "east"))
        horizontal = wall in ("south", "north")
        lo, hi = (x0, x1) if horizontal else (y0, y1)
        if hi - lo < spec.along + 0.2:
            return False
        mid = rng.uniform(lo + spec.along / 2 + 0.1, hi - spec.along / 2 - 0.1)
        if wall == "south":
            cx, cy, sx, sy = mid, y0 + spec.out / 2, spec.along, spec.out
        elif wall == "north":
            cx, cy, sx, sy = mid, y1 - spec.out / 2, spec.along, spec.out
        elif wall == "west":
            cx, cy, sx, sy = x0 + spec.out / 2, mid, spec.out, spec.along
        else:
            cx, cy, sx, sy = x1 - spec.out / 2, mid, spec.out, spec.along
        box = (cx - sx / 2, cy - sy / 2, cx + sx / 2, cy + sy / 2)
        if spec.place == "hung":
            key = (
                region.floor,
                wall,
                round(y0 if wall == "south" else y1 if wall == "north" else x0 if wall == "west" else x1, 3),
            )
            taken = self._hung.setdefault(key, [])
            span = (mid - spec.along / 2, mid + spec.along / 2)
            if any(a < span[1] and span[0] < b for a, b in taken) or self._blocks_opening(region, box):
                return False
            taken.append(span)
            self._add(spec.name, region, (cx, cy, base + spec.z + spec.height / 2), (sx, sy, spec.height))
            return True
        if not self._free(region.floor, box):
            return False
        self.keep_clear(region, box)
        self._add(spec.name, region, (cx, cy, base + spec.height / 2), (sx, sy, spec.height))
        return True

    def _blocks_opening(self, region: Region, box: tuple[float, float, float, float]) -> bool:
        for o in self.plan.openings:
            if o.floor != region.floor:
                continue
            ox, oy = o.center
            half = (o.hi - o.lo) / 2 + 0.2
            door_box = (
                (ox - half, oy - 0.3, ox + half, oy + 0.3)
                if o.axis == "x"
                else (ox - 0.3, oy - half, ox + 0.3, oy + half)
            )
            if _overlap(box, door_box):
                return True
        return False


def doorway_clearance(plan: FloorPlan) -> list[tuple[int, tuple[float, float, float, float]]]:
    """Floor areas kept free in front of and behind every opening, per floor."""
    out = []
    for o in plan.openings:
        ox, oy = o.center
        half = (o.hi - o.lo) / 2 + 0.3
        box = (
            (ox - half, oy - 1.1, ox + half, oy + 1.1)
            if o.axis == "x"
            else (ox - 1.1, oy - half, ox + 1.1, oy + half)
        )
        out.append((o.floor, box))
    return out


def furnish_house(plan: FloorPlan, rng: random.Random) -> list[SceneObject]:
    """Every object of the house; ids are "0", "1", ... like REVERIE's per-house object ids."""
    furnisher = Furnisher(plan, rng)
    for floor, box in doorway_clearance(plan):
        furnisher._floor_boxes.setdefault(floor, []).append(box)
    a = plan.stair_foot_x
    y_lo, y_hi = plan.stair_y - STAIR_WIDTH / 2, plan.stair_y + STAIR_WIDTH / 2
    for region in plan.regions:
        if region.kind == "staircase":
            # the flight itself, the railing along its open side, and the area kept clear around it
            furnisher.keep_clear(region, (a - 0.9, y_lo - 0.3, a + STAIR_RUN + 1.3, y_hi + 0.3))
            # the flight as two boxes (lower and upper half), so cameras on the steps stand above them
            for k in (0, 1):
                furnisher._add(
                    "stair",
                    region,
                    (a + STAIR_RUN * (k + 0.5) / 2, plan.stair_y, FLOOR_HEIGHT * (k + 0.5) / 2),
                    (STAIR_RUN / 2, STAIR_WIDTH, FLOOR_HEIGHT / 2),
                )
            # the railing along the open side, 0.9 m above the steps, in the same two halves
            for k in (0, 1):
                low, high = FLOOR_HEIGHT * k / 2, FLOOR_HEIGHT * (k + 1) / 2 + 0.9
                furnisher._add(
                    "railing",
                    region,
                    (a + STAIR_RUN * (k + 0.5) / 2, y_hi + 0.03, (low + high) / 2),
                    (STAIR_RUN / 2, 0.06, high - low),
                )
            r = region.rect
            furnisher.furnish(region, STAIR_HALL_EXTRAS, (r.x0, r.y0, a - 0.2, r.y1))
        elif region.kind == "landing":
            r = region.rect
            top = a + STAIR_RUN
            furnisher.keep_clear(region, (r.x0, r.y0, top, r.y1))  # the stair well
            furnisher._add(
                "railing",
                region,
                ((r.x0 + top) / 2, y_hi + 0.3, FLOOR_HEIGHT + 0.45),
                (top - r.x0, 0.06, 0.9),
            )
            furnisher.furnish(region, STAIR_HALL_EXTRAS, (top, r.y0, r.x1, r.y1))
        else:
            furnisher.furnish(region, CATALOGUE[region.kind])
    for o in plan.openings:
        if o.is_door:
            room = plan.region(o.regions[0])
            ox, oy = o.center
            size = (DOOR_WIDTH, 0.05, 2.05) if o.axis == "x" else (0.05, DOOR_WIDTH, 2.05)
            furnisher._add("door", room, (ox, oy, room.floor * FLOOR_HEIGHT + 1.025), size)
    return furnisher.objects
