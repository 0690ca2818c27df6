"""Matterport3D navigation graphs: reading connectivity files, metric shortest paths, candidates."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from itertools import compress
from pathlib import Path

import numpy as np

from syfis.errors import DataError, ProblemSink
from syfis.io.jsonio import read_json
from syfis.world import geometry

CONNECTIVITY_SUFFIX = "_connectivity.json"


@dataclass(frozen=True)
class Candidate:
    """A navigable neighbour as the simulator reports it from a viewpoint.

    ``heading`` and ``elevation`` are absolute (radians) from the source camera; ``point_id`` is the
    discretized view (0-35) the simulator places it in; ``distance`` is metres.
    """

    viewpoint: str
    heading: float
    elevation: float
    distance: float
    point_id: int

    def rel_heading(self, agent_view: int) -> float:
        """Heading relative to an agent looking along view ``agent_view``, in (-pi, pi]."""
        return geometry.relative_heading(self.heading, geometry.view_heading(agent_view))


class NavGraph:
    """One scan's navigation graph.

    An edge i–j exists when record i has ``unobstructed[j]`` and both nodes are ``included``;
    its weight is the Euclidean distance between the camera positions.
    """

    def __init__(self, scan: str, ids: list[str], positions: np.ndarray, neighbors: dict[str, list[str]],
                 heights: dict[str, float] | None = None) -> None:
        self.scan = scan
        self.ids = ids
        self.index = {vp: i for i, vp in enumerate(ids)}
        self.positions = np.asarray(positions, dtype=np.float64)
        # The simulator holds positions as float32; directions are computed from those.
        self.positions32 = self.positions.astype(np.float32)
        self.neighbors = neighbors
        self.heights = heights or {}
        self._candidates: dict[str, list[Candidate]] = {}

    def __contains__(self, viewpoint: str) -> bool:
        return viewpoint in self.neighbors

    def __len__(self) -> int:
        return len(self.neighbors)

    @property
    def viewpoints(self) -> list[str]:
        """Included viewpoints, in file order."""
        return [vp for vp in self.ids if vp in self.neighbors]

    def position(self, viewpoint: str) -> np.ndarray:
        return self.positions[self.index[viewpoint]]

    def has_edge(self, a: str, b: str) -> bool:
        return b in self.neighbors.get(a, ())

    def edge_length(self, a: str, b: str) -> float:
        return float(np.linalg.norm(self.position(a) - self.position(b)))

    def direction(self, a: str, b: str) -> tuple[float, float]:
        """(heading, elevation) of the vector from camera a to camera b."""
        d = self.positions32[self.index[b]] - self.positions32[self.index[a]]
        dx, dy, dz = (float(v) for v in d)
        return geometry.heading_of(dx, dy), geometry.elevation_of(dx, dy, dz)

    def candidates(self, viewpoint: str) -> list[Candidate]:
        """The navigable neighbours of ``viewpoint`` with their geometry and pointId, in file order."""
        if not self._candidates and self.neighbors:
            self._candidates = self._all_candidates()
        return self._candidates[viewpoint] if viewpoint in self.neighbors else self.neighbors[viewpoint]

    def _all_candidates(self) -> dict[str, list[Candidate]]:
        """Every viewpoint's candidates at once: the pointIds in one numpy pass (``geometry.point_ids``);
        headings, elevations and lengths with the same scalar operations as :meth:`direction` and
        :meth:`edge_length`, so the values are those of one viewpoint at a time."""
        src = [vp for vp, nbs in self.neighbors.items() for _ in nbs]
        dst = [nb for nbs in self.neighbors.values() for nb in nbs]
        a = np.array([self.index[v] for v in src], dtype=np.int64)
        b = np.array([self.index[v] for v in dst], dtype=np.int64)
        d32 = (self.positions32[b] - self.positions32[a]).tolist()
        directions = [(geometry.heading_of(dx, dy), geometry.elevation_of(dx, dy, dz)) for dx, dy, dz in d32]
        # np.linalg.norm of a vector is sqrt(x.dot(x)); the same dot, row by row.
        lengths = [math.sqrt(row.dot(row)) for row in self.positions[a] - self.positions[b]]
        headings, elevations = np.array(directions, dtype=np.float64).reshape(-1, 2).T
        points = geometry.point_ids(headings, elevations)
        out: dict[str, list[Candidate]] = {vp: [] for vp in self.neighbors}
        for k, (vp, nb) in enumerate(zip(src, dst, strict=True)):
            out[vp].append(Candidate(nb, directions[k][0], directions[k][1], lengths[k], int(points[k])))
        return out

    def candidate(self, viewpoint: str, target: str) -> Candidate:
        for cand in self.candidates(viewpoint):
            if cand.viewpoint == target:
                return cand
        raise KeyError(f"{target} is not a candidate of {viewpoint} in scan {self.scan}")

    # --- shortest paths -------------------------------------------------------------------------

    @cached_property
    def _all_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """All-pairs shortest distances and next hops (Floyd–Warshall; graphs have ≤ 350 nodes)."""
        n = len(self.ids)
        dist = np.full((n, n), np.inf)
        nxt = np.full((n, n), -1, dtype=np.int64)
        for vp, nbs in self.neighbors.items():
            i = self.index[vp]
            dist[i, i] = 0.0
            nxt[i, i] = i
            for nb in nbs:
                j = self.index[nb]
                w = self.edge_length(vp, nb)
                # Navigation is undirected for distances, as in the R2R evaluation code.
                for a, b in ((i, j), (j, i)):
                    if w < dist[a, b]:
                        dist[a, b] = w
                        nxt[a, b] = b
        for k in range(n):
            through = dist[:, k, None] + dist[None, k, :]
            better = through < dist
            if better.any():
                dist = np.where(better, through, dist)
                nxt = np.where(better, nxt[:, k, None], nxt)
        return dist, nxt

    def distance(self, a: str, b: str) -> float:
        """Shortest-path distance in metres (inf when unreachable)."""
        dist, _ = self._all_pairs
        return float(dist[self.index[a], self.index[b]])

    def distances_from(self, a: str) -> np.ndarray:
        """Shortest distances from ``a`` to every node, indexed like ``ids``."""
        return self._all_pairs[0][self.index[a]]

    def shortest_path(self, a: str, b: str) -> list[str]:
        """Viewpoints of the shortest path from a to b, both ends included."""
        _, nxt = self._all_pairs
        i, j = self.index[a], self.index[b]
        if nxt[i, j] < 0:
            raise ValueError(f"{b} is unreachable from {a} in scan {self.scan}")
        path = [i]
        while i != j:
            i = int(nxt[i, j])
            path.append(i)
        return [self.ids[k] for k in path]

    def path_length(self, path: list[str]) -> float:
        return sum(self.edge_length(a, b) for a, b in zip(path, path[1:], strict=False))


# --- reading ------------------------------------------------------------------------------------


def scan_of_connectivity_file(path: Path) -> str:
    return path.name[: -len(CONNECTIVITY_SUFFIX)]


_NUMBER_TYPES = {int, float}


def parse_connectivity(records: object, scan: str, file: str | Path, sink: ProblemSink) -> NavGraph | None:
    """Build a graph from parsed connectivity JSON, reporting every malformed record to ``sink``."""
    if not isinstance(records, list) or not records:
        sink.add(file, "", "expected a non-empty JSON list of viewpoint records")
        return None
    n = len(records)
    ids: list[str] = []
    positions = np.zeros((n, 3))
    included: list[bool] = []
    heights: dict[str, float] = {}
    ok = True
    for i, rec in enumerate(records):
        where = f"record {i}"
        if not isinstance(rec, dict):
            sink.add(file, where, "record is not an object")
            ids.append(f"<bad {i}>")
            included.append(False)
            ok = False
            continue
        vp = rec.get("image_id")
        ids.append(vp if isinstance(vp, str) else f"<bad {i}>")
        where = f"record {i} ({vp})"
        if not isinstance(vp, str) or not vp:
            sink.add(file, where, "missing or non-string 'image_id'")
            ok = False
        pose = rec.get("pose")
        # type() in {int, float} excludes bool (bool has no subclasses); map runs at C speed.
        if not (isinstance(pose, list) and len(pose) == 16
                and set(map(type, pose)) <= _NUMBER_TYPES and all(map(math.isfinite, pose))):
            got = f"{len(pose)} values" if isinstance(pose, list) else type(pose).__name__
            sink.add(file, where, f"'pose' must be 16 finite numbers (4×4 row-major), got {got}")
            ok = False
        else:
            positions[i] = (pose[3], pose[7], pose[11])
        inc = rec.get("included")
        if not isinstance(inc, bool):
            sink.add(file, where, "'included' must be true or false")
            ok = False
        included.append(bool(inc))
        for key in ("unobstructed", "visible"):
            flags = rec.get(key)
            # type() is bool ⇔ isinstance(·, bool) (bool has no subclasses); map/set run at C speed.
            if not (isinstance(flags, list) and len(flags) == n and set(map(type, flags)) <= {bool}):
                sink.add(file, where, f"'{key}' must be a list of {n} booleans (one per record)")
                ok = False
        if isinstance(rec.get("height"), (int, float)):
            heights[ids[-1]] = float(rec["height"])
    if len(set(ids)) != len(ids):
        seen: set[str] = set()
        for i, vp in enumerate(ids):
            if vp in seen:
                sink.add(file, f"record {i} ({vp})", "duplicate 'image_id'")
                ok = False
            seen.add(vp)
    if not ok:
        return None
    neighbors: dict[str, list[str]] = {}
    for i, rec in enumerate(records):
        if not included[i]:
            continue
        free = compress(range(n), rec["unobstructed"])  # only the True flags are visited
        neighbors[ids[i]] = [ids[j] for j in free if included[j] and j != i]
    return NavGraph(scan, ids, positions, neighbors, heights)


def load_graph(path: str | Path, sink: ProblemSink | None = None) -> NavGraph | None:
    """Read ``<scan>_connectivity.json``. Raises :class:`DataError` unless a non-strict sink is given."""
    path = Path(path)
    sink = ProblemSink(strict=True) if sink is None else sink
    if not path.name.endswith(CONNECTIVITY_SUFFIX):
        raise DataError(path, "", f"a connectivity file must be named <scan>{CONNECTIVITY_SUFFIX}")
    try:
        records = read_json(path)
    except DataError as e:
        if sink.strict:
            raise
        sink.problems.append(e.problem)
        return None
    return parse_connectivity(records, scan_of_connectivity_file(path), path, sink)


class GraphStore:
    """Lazily loaded graphs of a connectivity folder, one per scan."""

    def __init__(self, connectivity_dir: str | Path) -> None:
        self.dir = Path(connectivity_dir)
        if not self.dir.is_dir():
            raise DataError(self.dir, "", "connectivity folder not found",
                            "a data dir needs connectivity/<scan>_connectivity.json; see docs/data.md")
        self._graphs: dict[str, NavGraph] = {}

    def scans(self) -> list[str]:
        return sorted(scan_of_connectivity_file(p) for p in self.dir.glob(f"*{CONNECTIVITY_SUFFIX}"))

    def path_of(self, scan: str) -> Path:
        return self.dir / f"{scan}{CONNECTIVITY_SUFFIX}"

    def __contains__(self, scan: str) -> bool:
        return scan in self._graphs or self.path_of(scan).is_file()

    def __getitem__(self, scan: str) -> NavGraph:
        graph = self._graphs.get(scan)
        if graph is None:
            if not self.path_of(scan).is_file():
                raise DataError(self.path_of(scan), "", f"unknown scan {scan!r}: no connectivity file")
            graph = load_graph(self.path_of(scan))
            assert graph is not None
            self._graphs[scan] = graph
        return graph


def agent_views(graph: NavGraph, path: list[str], start_heading: float) -> list[int]:
    """The agent's view index at each viewpoint of ``path``.

    At the start it is the level view nearest ``start_heading``; after each move it is the pointId of
    the candidate moved through, as in the simulator's discretized action space.
    """
    views = [geometry.start_view_index(start_heading)]
    for a, b in zip(path, path[1:], strict=False):
        views.append(graph.candidate(a, b).point_id)
    return views
