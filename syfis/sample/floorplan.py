"""Floor plans of the sample houses: rooms as axis-aligned rectangles, walls with openings, stairs.

A house has two floors of the same footprint. Each floor is a corridor running along x with rooms
north and south of it; a stair hall at the south-east end holds a straight staircase rising along +x.
Walls are the edges of the room rectangles; doors and open-plan passages are openings cut into them.
Line of sight on a floor is blocked by any wall crossed outside an opening.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field

import numpy as np

FLOOR_HEIGHT = 3.0
CAMERA_HEIGHT = 1.5
STAIR_RUN = 4.0  # horizontal length of the flight: 3 m rise over 4 m run, about 37° as in real houses
STAIR_WIDTH = 1.1
DOOR_WIDTH = 0.9

GROUND_ROOMS = ("kitchen", "living room", "dining room", "bathroom", "office", "laundry room", "family room")
UPPER_ROOMS = ("bedroom", "bedroom", "bathroom", "bedroom", "office", "laundry room", "family room")


@dataclass(frozen=True)
class Rect:
    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def width(self) -> float:
        return self.x1 - self.x0

    @property
    def depth(self) -> float:
        return self.y1 - self.y0

    @property
    def center(self) -> tuple[float, float]:
        return ((self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2)

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        return self.x0 + margin <= x <= self.x1 - margin and self.y0 + margin <= y <= self.y1 - margin


@dataclass(frozen=True)
class Region:
    """A room, corridor or stair hall on one floor. ``kind`` is the room type used in instructions."""

    rid: int
    kind: str
    floor: int
    rect: Rect


@dataclass(frozen=True)
class Opening:
    """A gap in a wall line: ``axis`` 'x' means the wall runs along x at y = ``at``; 'y' at x = ``at``."""

    floor: int
    axis: str
    at: float
    lo: float
    hi: float
    regions: tuple[int, int]
    is_door: bool = True

    @property
    def center(self) -> tuple[float, float]:
        mid = (self.lo + self.hi) / 2
        return (mid, self.at) if self.axis == "x" else (self.at, mid)


@dataclass
class FloorPlan:
    width: float
    south_depth: float
    corridor_width: float
    north_depth: float
    regions: list[Region] = field(default_factory=list)
    openings: list[Opening] = field(default_factory=list)
    stair_foot_x: float = 0.0  # x where the flight starts (floor 0)
    stair_y: float = 0.0  # centre line of the flight

    @property
    def depth(self) -> float:
        return self.south_depth + self.corridor_width + self.north_depth

    def region(self, rid: int) -> Region:
        return self.regions[rid]

    def region_at(self, floor: int, x: float, y: float) -> Region | None:
        for r in self.regions:
            if r.floor == floor and r.rect.contains(x, y):
                return r
        return None

    def line_of_sight(self, floor: int, p: tuple[float, float], q: tuple[float, float]) -> bool:
        """True when the segment p→q on ``floor`` crosses no wall outside an opening."""
        return bool(self.lines_of_sight(floor, p, np.asarray([q], dtype=np.float64))[0])

    def lines_of_sight(self, floor: int, p: tuple[float, float], targets: np.ndarray) -> np.ndarray:
        """Vectorised :meth:`line_of_sight` from p to each row of ``targets`` (K, 2) -> bool (K,)."""
        clear = np.ones(len(targets), dtype=bool)
        px, py = p
        for axis, (at, lo, hi, gaps_lo, gaps_hi) in self._walls(floor).items():
            across_p, along_p = (py, px) if axis == "x" else (px, py)
            across_q, along_q = (
                (targets[:, 1], targets[:, 0]) if axis == "x" else (targets[:, 0], targets[:, 1])
            )
            dp = across_p - at[None, :]  # (1, n_walls)
            dq = across_q[:, None] - at[None, :]  # (K, n_walls)
            # strict crossing: a segment ending on a wall line (doorway viewpoints) does not cross it
            crosses = dp * dq < 0
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(crosses, dp / (dp - dq), 0.0)
            hit = along_p + t * (along_q[:, None] - along_p)
            on_wall = crosses & (hit >= lo - 1e-9) & (hit <= hi + 1e-9)
            in_gap = ((hit[:, :, None] >= gaps_lo[None]) & (hit[:, :, None] <= gaps_hi[None])).any(axis=2)
            clear &= ~(on_wall & ~in_gap).any(axis=1)
        return clear

    def _walls(self, floor: int) -> dict[str, tuple[np.ndarray, ...]]:
        """Per wall orientation: line positions, extents, and the openings on each wall's line."""
        cache = self.__dict__.setdefault("_wall_cache", {})
        if floor in cache:
            return cache[floor]
        out = {}
        for axis in ("x", "y"):
            walls = []
            for region in self.regions:
                if region.floor != floor:
                    continue
                r = region.rect
                if axis == "x":
                    walls += [(r.y0, r.x0, r.x1), (r.y1, r.x0, r.x1)]
                else:
                    walls += [(r.x0, r.y0, r.y1), (r.x1, r.y0, r.y1)]
            gaps = [
                [
                    (o.lo, o.hi)
                    for o in self.openings
                    if o.floor == floor and o.axis == axis and abs(o.at - w[0]) < 1e-6
                ]
                for w in walls
            ]
            width = max(1, max(len(g) for g in gaps))
            gaps_lo = np.full((len(walls), width), np.inf)
            gaps_hi = np.full((len(walls), width), -np.inf)
            for i, g in enumerate(gaps):
                for k, (lo, hi) in enumerate(g):
                    gaps_lo[i, k], gaps_hi[i, k] = lo, hi
            arr = np.asarray(walls, dtype=np.float64)
            out[axis] = (arr[:, 0], arr[:, 1], arr[:, 2], gaps_lo, gaps_hi)
        cache[floor] = out
        return out


def _split(total: float, n: int, rng: random.Random, minimum: float) -> list[float]:
    """Cut a length into n parts of at least ``minimum`` each, randomly."""
    weights = [rng.uniform(0.8, 1.3) for _ in range(n)]
    spare = total - n * minimum
    parts = [minimum + spare * w / sum(weights) for w in weights]
    return parts


def generate_floorplan(rng: random.Random) -> FloorPlan:
    """A two-floor plan: corridor along x, rooms both sides, stair hall at the south-east end."""
    width = round(rng.uniform(12.0, 15.0), 2)
    south = round(rng.uniform(3.6, 4.4), 2)
    corridor = round(rng.uniform(1.6, 2.0), 2)
    north = round(rng.uniform(3.6, 4.6), 2)
    plan = FloorPlan(width, south, corridor, north)
    stair_hall_len = 0.9 + STAIR_RUN + 1.3
    plan.stair_foot_x = width - stair_hall_len + 0.9
    plan.stair_y = south - STAIR_WIDTH / 2 - 0.45
    y_c0, y_c1 = south, south + corridor

    for floor in (0, 1):
        pool = list(GROUND_ROOMS if floor == 0 else UPPER_ROOMS)
        corridor_region = _add(plan, "hallway", floor, Rect(0.0, y_c0, width, y_c1))
        hall_kind = "staircase" if floor == 0 else "landing"
        hall = _add(plan, hall_kind, floor, Rect(width - stair_hall_len, 0.0, width, south))
        if floor == 0:  # the foot of the stairs opens onto the corridor
            _open(
                plan,
                floor,
                "x",
                y_c0,
                hall.rect.x0 + 0.1,
                hall.rect.x0 + 1.7,
                hall.rid,
                corridor_region.rid,
                door=False,
            )
        else:  # upstairs only the top landing does; the rest of the hall is the stair well
            _open(plan, floor, "x", y_c0, width - 1.8, width - 0.1, hall.rid, corridor_region.rid, door=False)

        south_len = width - stair_hall_len
        n_south = 1 if south_len < 7.0 else 2
        n_north = 3 if width > 13.2 else 2
        kinds = _room_kinds(pool, n_south + n_north, floor, rng)
        x = 0.0
        rooms: list[Region] = []
        for k, w in enumerate(_split(south_len, n_south, rng, 2.6)):
            rooms.append(_add(plan, kinds[k], floor, Rect(round(x, 3), 0.0, round(x + w, 3), south)))
            x += w
        x = 0.0
        for k, w in enumerate(_split(width, n_north, rng, 2.8)):
            rooms.append(
                _add(plan, kinds[n_south + k], floor, Rect(round(x, 3), y_c1, round(x + w, 3), plan.depth))
            )
            x += w
        for room in rooms:
            r = room.rect
            wall_y = r.y1 if r.y1 <= y_c0 + 1e-9 else r.y0
            lo = rng.uniform(r.x0 + 0.35, r.x1 - 0.35 - DOOR_WIDTH)
            _open(
                plan,
                floor,
                "x",
                wall_y,
                round(lo, 3),
                round(lo + DOOR_WIDTH, 3),
                room.rid,
                corridor_region.rid,
            )
        # open-plan passages between some neighbouring rooms on the same side (kitchen–dining etc.)
        for a, b in zip(rooms, rooms[1:], strict=False):
            same_side = abs(a.rect.y0 - b.rect.y0) < 1e-9 and abs(a.rect.x1 - b.rect.x0) < 1e-9
            if same_side and {a.kind, b.kind} <= {"kitchen", "dining room", "living room", "family room"}:
                mid = (max(a.rect.y0, b.rect.y0) + min(a.rect.y1, b.rect.y1)) / 2
                # kitchen–dining gets a door; other pairs a wide open-plan passage (no door, no doorway sweep)
                door = {a.kind, b.kind} == {"kitchen", "dining room"}
                half = DOOR_WIDTH / 2 if door else 1.1
                _open(
                    plan,
                    floor,
                    "y",
                    a.rect.x1,
                    round(mid - half, 3),
                    round(mid + half, 3),
                    a.rid,
                    b.rid,
                    door=door,
                )
    return plan


def _room_kinds(pool: list[str], n: int, floor: int, rng: random.Random) -> list[str]:
    """Room types for one floor: the essentials first (kitchen + living room below, bedroom above)."""
    must = ["kitchen", "living room"] if floor == 0 else ["bedroom", "bathroom"]
    rest = [k for k in pool if k not in must or pool.count(k) > 1]
    rng.shuffle(rest)
    kinds = (must + rest)[:n]
    rng.shuffle(kinds)
    return kinds


def _add(plan: FloorPlan, kind: str, floor: int, rect: Rect) -> Region:
    region = Region(len(plan.regions), kind, floor, rect)
    plan.regions.append(region)
    return region


def _open(
    plan: FloorPlan, floor: int, axis: str, at: float, lo: float, hi: float, a: int, b: int, door: bool = True
) -> None:
    plan.openings.append(Opening(floor, axis, at, lo, hi, (a, b), door))
