"""A whole sample house: floor plan, furniture, camera viewpoints and the navigation edges between them.

Viewpoints sit on a jittered grid in every room (about 2 m apart, like Matterport3D sweeps), along the
corridor, in every doorway, and on the staircase (foot, two on the flight, top), so moves up and down
the stairs climb 34–37°. Two viewpoints are joined when they see each other on their floor and are at
most ``MAX_EDGE`` metres apart; the stair viewpoints are joined in a chain.
"""

from __future__ import annotations

import hashlib
import math
import random
from dataclasses import dataclass, field

import numpy as np

from syfis.runtime.determinism import stable_seed
from syfis.sample.floorplan import (
    CAMERA_HEIGHT,
    FLOOR_HEIGHT,
    STAIR_RUN,
    FloorPlan,
    Region,
    generate_floorplan,
)
from syfis.sample.furniture import SceneObject, furnish_house
from syfis.world import geometry

MAX_EDGE = 3.4
MAX_VISIBLE = 10.0
_BASE62 = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"


@dataclass(frozen=True)
class Viewpoint:
    vid: str
    x: float
    y: float
    z: float  # camera height in world coordinates
    region: int
    floor: int
    kind: str  # "room" | "door" | "stair"
    included: bool = True
    height: float = CAMERA_HEIGHT  # camera above the floor beneath it (the connectivity ``height``)
    heading: float = 0.0  # yaw of the sweep's first image, only used for the pose rotation

    @property
    def position(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.z)


@dataclass
class House:
    scan: str
    plan: FloorPlan
    objects: list[SceneObject]
    viewpoints: list[Viewpoint]
    edges: set[tuple[int, int]] = field(default_factory=set)  # index pairs, i < j
    visible: set[tuple[int, int]] = field(default_factory=set)

    def region_of(self, vp: Viewpoint) -> Region:
        return self.plan.region(vp.region)

    def by_id(self) -> dict[str, Viewpoint]:
        return {vp.vid: vp for vp in self.viewpoints}


def scan_id(seed: int, index: int) -> str:
    """An 11-character id shaped like a Matterport3D scan id (e.g. ``17DRP5sb8fy``)."""
    digest = int.from_bytes(
        hashlib.blake2b(f"syfis-sample-scan\x1f{seed}\x1f{index}".encode(), digest_size=16).digest(), "little"
    )
    chars = []
    for _ in range(11):
        digest, r = divmod(digest, 62)
        chars.append(_BASE62[r])
    return "".join(chars)


def viewpoint_id(scan: str, index: int) -> str:
    """A 32-hex-digit id shaped like a Matterport3D panorama id."""
    return hashlib.blake2b(f"syfis-sample-vp\x1f{scan}\x1f{index}".encode(), digest_size=16).hexdigest()


def _standing(objects: list[SceneObject], floor: int) -> list[tuple[float, float, float, float]]:
    """Footprints of objects a camera tripod cannot stand in (rugs and doors excepted)."""
    base = floor * FLOOR_HEIGHT
    out = []
    for o in objects:
        bottom = o.center[2] - o.size[2] / 2
        if o.name in ("rug", "door", "stair", "railing") or not (base - 0.1 <= bottom < base + 1.2):
            continue
        out.append(o.footprint(0.35))
    return out


def _grid(lo: float, hi: float, margin: float) -> list[float]:
    usable = hi - lo - 2 * margin
    if usable <= 0.3:
        return [(lo + hi) / 2]
    n = 1 + int(usable / 2.2 + 0.4)
    if n == 1:
        return [(lo + hi) / 2]
    return [lo + margin + usable * k / (n - 1) for k in range(n)]


def _room_points(
    region: Region, blocked: list[tuple[float, float, float, float]], rng: random.Random
) -> list[tuple[float, float]]:
    r = region.rect
    points = []
    for gx in _grid(r.x0, r.x1, 0.75):
        for gy in _grid(r.y0, r.y1, 0.75):
            x, y = gx + rng.uniform(-0.2, 0.2), gy + rng.uniform(-0.2, 0.2)
            spot = _free_spot(x, y, region, blocked)
            if spot is not None and all(math.dist(spot, p) > 1.0 for p in points):
                points.append(spot)
    if not points:
        spot = _free_spot(*r.center, region, blocked, reach=3.0)
        if spot is not None:
            points.append(spot)
    return points


def _free_spot(
    x: float, y: float, region: Region, blocked: list[tuple[float, float, float, float]], reach: float = 0.8
) -> tuple[float, float] | None:
    """The free point nearest (x, y) on a 0.1 m lattice within ``reach``, inside the room."""
    steps = np.arange(-int(reach / 0.1), int(reach / 0.1) + 1) * 0.1
    px = (x + steps[:, None] + 0 * steps[None, :]).ravel()
    py = (y + 0 * steps[:, None] + steps[None, :]).ravel()
    r = region.rect
    ok = (px >= r.x0 + 0.45) & (px <= r.x1 - 0.45) & (py >= r.y0 + 0.45) & (py <= r.y1 - 0.45)
    if blocked:
        b = np.asarray(blocked)
        inside = (
            (px[:, None] >= b[None, :, 0])
            & (px[:, None] <= b[None, :, 2])
            & (py[:, None] >= b[None, :, 1])
            & (py[:, None] <= b[None, :, 3])
        ).any(axis=1)
        ok &= ~inside
    if not ok.any():
        return None
    d = np.hypot(px - x, py - y)
    k = int(np.argmin(np.where(ok, d, np.inf)))  # ties: the first in lattice order
    return (float(px[k]), float(py[k]))


def _place_viewpoints(
    plan: FloorPlan, objects: list[SceneObject], scan: str, rng: random.Random
) -> tuple[list[Viewpoint], list[list[int]]]:
    """Viewpoints in file order, plus the chain of stair viewpoint indices."""
    pts: list[tuple[float, float, float, Region, str, float]] = []  # x, y, floor z, region, kind, height
    blocked = {floor: _standing(objects, floor) for floor in (0, 1)}
    for region in plan.regions:
        base = region.floor * FLOOR_HEIGHT
        if region.kind == "hallway":
            r = region.rect
            n = max(2, round((r.width - 1.4) / 2.0) + 1)
            for k in range(n):
                x = r.x0 + 0.7 + (r.width - 1.4) * k / (n - 1) + rng.uniform(-0.15, 0.15)
                y = r.center[1] + rng.uniform(-0.15, 0.15)
                pts.append((x, y, base, region, "room", CAMERA_HEIGHT))
        elif region.kind in ("staircase", "landing"):
            continue
        else:
            for x, y in _room_points(region, blocked[region.floor], rng):
                pts.append((x, y, base, region, "room", CAMERA_HEIGHT))
    for o in plan.openings:
        if o.is_door:
            ox, oy = o.center
            room = plan.region(o.regions[0])
            pts.append((ox, oy, room.floor * FLOOR_HEIGHT, room, "door", CAMERA_HEIGHT))
    # the staircase: foot (floor 0), two on the flight, top (floor 1)
    a, sy = plan.stair_foot_x, plan.stair_y
    hall = next(r for r in plan.regions if r.kind == "staircase")
    landing = next(r for r in plan.regions if r.kind == "landing")
    slope = FLOOR_HEIGHT / STAIR_RUN
    stairs = [
        (a - 0.15, 0.0, hall, "room"),
        (a + STAIR_RUN / 3, slope * STAIR_RUN / 3, hall, "stair"),
        (a + 2 * STAIR_RUN / 3, slope * 2 * STAIR_RUN / 3, hall, "stair"),
        (a + STAIR_RUN + 0.15, FLOOR_HEIGHT, landing, "room"),
    ]
    first_stair = len(pts)
    for x, z, region, kind in stairs:
        pts.append((x, sy, z, region, kind, CAMERA_HEIGHT))
    viewpoints = []
    for i, (x, y, base, region, kind, height) in enumerate(pts):
        # tripods stand a little higher or lower from sweep to sweep, like the real ``height`` values
        h = height + rng.uniform(-0.06, 0.06)
        viewpoints.append(
            Viewpoint(
                viewpoint_id(scan, i),
                round(x, 4),
                round(y, 4),
                round(base + h, 4),
                region.rid,
                region.floor,
                kind,
                True,
                h,
                rng.uniform(-math.pi, math.pi),
            )
        )
    return viewpoints, [list(range(first_stair, first_stair + len(stairs)))]


def _may_see(a: Viewpoint, b: Viewpoint) -> bool:
    """Same floor and off the flight (stair viewpoints are joined only along the flight)."""
    return a.kind != "stair" and b.kind != "stair" and a.floor == b.floor


def _connected(n: int, edges: set[tuple[int, int]], nodes: list[int]) -> bool:
    adj: dict[int, list[int]] = {i: [] for i in range(n)}
    for i, j in edges:
        adj[i].append(j)
        adj[j].append(i)
    seen = {nodes[0]}
    stack = [nodes[0]]
    while stack:
        for nb in adj[stack.pop()]:
            if nb not in seen:
                seen.add(nb)
                stack.append(nb)
    return all(i in seen for i in nodes)


def _one_edge_per_view(house: House, keep: set[tuple[int, int]]) -> None:
    """Drop edges, longest first, while another edge leaves one of their ends through the same view
    (pointId) and the house stays connected: the features cannot tell two such candidates apart.
    Edges in ``keep`` (the flight) stay."""
    n = len(house.viewpoints)
    pos = np.array([vp.position for vp in house.viewpoints], dtype=np.float32)

    def neighbours(i: int) -> list[int]:
        return [b if a == i else a for a, b in house.edges if i in (a, b)]

    def view_of(i: int, j: int) -> int:
        dx, dy, dz = (float(v) for v in pos[j] - pos[i])
        return geometry.point_id(geometry.heading_of(dx, dy), geometry.elevation_of(dx, dy, dz))

    def shares_view(i: int, j: int) -> bool:
        v = view_of(i, j)
        return any(k != j and view_of(i, k) == v for k in neighbours(i))

    lengths = {e: float(np.linalg.norm(pos[e[0]] - pos[e[1]])) for e in house.edges}
    for e in sorted(house.edges - keep, key=lambda e: (-lengths[e], e)):
        i, j = e
        if (shares_view(i, j) or shares_view(j, i)) and _connected(n, house.edges - {e}, list(range(n))):
            house.edges.discard(e)


def _try_house(seed: int, index: int, attempt: int, one_edge_per_view: bool = False) -> House | None:
    rng = random.Random(stable_seed("syfis-sample-house", seed, index, attempt))
    scan = scan_id(seed, index)
    plan = generate_floorplan(rng)
    objects = furnish_house(plan, rng)
    viewpoints, chains = _place_viewpoints(plan, objects, scan, rng)
    house = House(scan, plan, objects, viewpoints)
    n = len(viewpoints)
    xy = np.array([[vp.x, vp.y] for vp in viewpoints])
    xyz = np.array([vp.position for vp in viewpoints])
    for i in range(n):
        a = viewpoints[i]
        others = [j for j in range(i + 1, n) if _may_see(a, viewpoints[j])]
        if not others:
            continue
        clear = plan.lines_of_sight(a.floor, (a.x, a.y), xy[others])
        dist = np.linalg.norm(xyz[others] - xyz[i], axis=1)
        for j, ok, d in zip(others, clear, dist, strict=True):
            if ok and d <= MAX_VISIBLE:
                house.visible.add((i, j))
            if ok and 0.5 <= d <= MAX_EDGE:
                house.edges.add((i, j))
    flight = set()
    for chain in chains:
        for i, j in zip(chain, chain[1:], strict=False):
            house.edges.add((i, j))
            house.visible.add((i, j))
            flight.add((i, j))
        house.visible.add((chain[0], chain[-1]))
    if not _connected(n, house.edges, list(range(n))):
        return None
    if one_edge_per_view:
        _one_edge_per_view(house, flight)
    _add_excluded(house, rng)
    return house


def _add_excluded(house: House, rng: random.Random) -> None:
    """One or two extra sweeps marked ``included: false``, as real scans have (outside or bad sweeps)."""
    rooms = [vp for vp in house.viewpoints if vp.kind == "room"]
    for _ in range(1 + rng.randrange(2)):
        near = rooms[rng.randrange(len(rooms))]
        k = len(house.viewpoints)
        vp = Viewpoint(
            viewpoint_id(house.scan, k),
            round(near.x + rng.uniform(-0.4, 0.4), 4),
            round(near.y + rng.uniform(-0.4, 0.4), 4),
            near.z,
            near.region,
            near.floor,
            "room",
            False,
            near.height,
            rng.uniform(-math.pi, math.pi),
        )
        house.viewpoints.append(vp)
        i = house.viewpoints.index(near)
        house.edges.add((i, k))
        house.visible.add((i, k))


def generate_house(seed: int, index: int, one_edge_per_view: bool = False) -> House:
    """House number ``index`` of the world with ``seed`` (regenerated until fully connected).

    ``one_edge_per_view`` (the ablation world) thins the edges so that, where the house stays connected,
    no two candidates of a viewpoint lie in the same view."""
    for attempt in range(50):
        house = _try_house(seed, index, attempt, one_edge_per_view)
        if house is not None:
            return house
    raise RuntimeError(f"could not generate a connected sample house (seed {seed}, index {index})")
