"""The graphs of a build as flat arrays: global viewpoint ids, directed edges, candidate lists.

Millions of steps are looked up with ``np.searchsorted`` on these arrays instead of per-step
Python calls; everything is derived from ``NavGraph.candidates`` so the geometry is the graph's.

A streaming build meets scans as it reads: :class:`GraphCatalog` loads each scan once, numbers
viewpoints and edges in first-seen order while reading (the *running* index: appending a scan never
renumbers earlier ones), and at the end gives the index in sorted scan order — the numbering the
rows are built with — plus the maps from running ids to final ids.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from syfis.world.graph import GraphStore, NavGraph


@dataclass(frozen=True)
class ScanPart:
    """One scan's viewpoints and edges with ids local to the scan (edges grouped by source)."""

    scan: str
    names: list[str]
    included: np.ndarray  # per name: an included viewpoint (a node of the graph), not only a record
    src: np.ndarray
    dst: np.ndarray
    heading: np.ndarray
    elevation: np.ndarray
    view: np.ndarray
    cand_start: np.ndarray
    cand_count: np.ndarray

    @classmethod
    def of(cls, graph: NavGraph) -> ScanPart:
        n = len(graph.ids)
        src, dst, heading, elevation, view = [], [], [], [], []
        cand_start = np.zeros(n, dtype=np.int64)
        cand_count = np.zeros(n, dtype=np.int64)
        for vp in graph.viewpoints:
            g = graph.index[vp]
            cands = graph.candidates(vp)
            cand_start[g] = len(src)
            cand_count[g] = len(cands)
            for c in cands:
                src.append(g)
                dst.append(graph.index[c.viewpoint])
                heading.append(c.heading)
                elevation.append(c.elevation)
                view.append(c.point_id)
        return cls(
            graph.scan,
            list(graph.ids),
            np.array([vp in graph for vp in graph.ids], dtype=bool),
            np.array(src, dtype=np.int64),
            np.array(dst, dtype=np.int64),
            np.array(heading, dtype=np.float64),
            np.array(elevation, dtype=np.float64),
            np.array(view, dtype=np.int64),
            cand_start,
            cand_count,
        )


class GraphIndex:
    """Scans of a build with one integer id (``gid``) per viewpoint and one per directed edge.

    Edges are grouped by source in ``NavGraph.candidates`` order (file order), so
    ``cand_start[g] : cand_start[g] + cand_count[g]`` are the candidates of viewpoint ``g``.
    Scans are numbered in ``order`` (default: sorted).
    """

    def __init__(self, graphs: dict[str, NavGraph], parts: dict[str, ScanPart] | None = None,
                 order: list[str] | None = None) -> None:
        self.scans = sorted(graphs) if order is None else list(order)
        self.graphs = graphs
        parts = parts if parts is not None else {s: ScanPart.of(graphs[s]) for s in self.scans}
        self.scan_offset: dict[str, int] = {}
        self.edge_offset: dict[str, int] = {}
        names: list[str] = []
        vp_scan, included, src, dst, heading, elevation, view, cand_start, cand_count = ([] for _ in range(9))
        edges = 0
        for s, scan in enumerate(self.scans):
            part = parts[scan]
            self.scan_offset[scan], self.edge_offset[scan] = len(names), edges
            vp_scan.append(np.full(len(part.names), s, dtype=np.int32))
            included.append(part.included)
            src.append(part.src + len(names))
            dst.append(part.dst + len(names))
            heading.append(part.heading)
            elevation.append(part.elevation)
            view.append(part.view)
            cand_start.append(part.cand_start + edges)
            cand_count.append(part.cand_count)
            names.extend(part.names)
            edges += len(part.src)

        def cat(arrays: list[np.ndarray], dtype) -> np.ndarray:
            return np.concatenate(arrays).astype(dtype, copy=False) if arrays else np.zeros(0, dtype=dtype)

        self.vp_names = names
        self.vp_scan = cat(vp_scan, np.int32)
        self.vp_included = cat(included, bool)
        self.num_vps = len(names)
        self.edge_src = cat(src, np.int64)
        self.edge_dst = cat(dst, np.int64)
        self.edge_heading = cat(heading, np.float64)
        self.edge_elevation = cat(elevation, np.float64)
        self.edge_view = cat(view, np.int64)
        self.cand_start = cat(cand_start, np.int64)
        self.cand_count = cat(cand_count, np.int64)
        starts = [self.scan_offset[scan] for scan in self.scans] + [len(names)]
        self._scan_start = np.array(starts, dtype=np.int64)
        self._edge_table: np.ndarray | None = None
        self._names: pa.Array | None = None

    @property
    def edge_rise(self) -> np.ndarray:
        """Height gained along each edge, metres (camera z of the target minus the source's)."""
        rise = self.__dict__.get("_edge_rise")
        if rise is None:
            heights = [self.graphs[s].positions[:, 2] for s in self.scans]
            z = np.concatenate(heights) if heights else np.zeros(0)
            rise = z[self.edge_dst] - z[self.edge_src]
            self.__dict__["_edge_rise"] = rise
        return rise

    def _edge_lookup(self) -> np.ndarray:
        """Edge id by (source, target's place in the source's scan): one dense int32 slot per pair.

        An edge never leaves its scan, and a scan has a few hundred viewpoints, so the table is small
        (10.8k viewpoints × 349 for Matterport3D: 15 MB) and a move's edge is one gather, not a search.
        """
        if self._edge_table is None:
            width = self._scan_width()
            table = np.full(self.num_vps * width, -1, dtype=np.int32)
            local = self.edge_dst - self._scan_start[self.vp_scan[self.edge_dst]]
            table[self.edge_src * width + local] = np.arange(len(self.edge_src), dtype=np.int32)
            self._edge_table = table
        return self._edge_table

    def _scan_width(self) -> int:
        return int(np.diff(self._scan_start).max(initial=1))

    def edge_of(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """Edge ids of (src, dst) pairs, −1 where dst is not a candidate of src."""
        src = np.asarray(src, dtype=np.int64)
        dst = np.asarray(dst, dtype=np.int64)
        if len(self.edge_src) == 0 or len(src) == 0:
            return np.full(len(src), -1, dtype=np.int64)
        width = self._scan_width()
        if self.num_vps * width > 1 << 25:  # huge scans (a table over 128 MB): search the sorted edge keys
            return self._edge_by_search(src, dst)
        local = dst - self._scan_start[self.vp_scan[src]]
        inside = (local >= 0) & (local < width)  # a target in another scan is never a candidate
        found = self._edge_lookup()[src * width + np.where(inside, local, 0)]
        return np.where(inside, found, -1).astype(np.int64)

    def _edge_by_search(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        keys = self.edge_src * self.num_vps + self.edge_dst
        order = np.argsort(keys, kind="stable")
        sorted_keys = keys[order]
        wanted = src * self.num_vps + dst
        pos = np.minimum(np.searchsorted(sorted_keys, wanted), len(sorted_keys) - 1)
        return np.where(sorted_keys[pos] == wanted, order[pos], -1)

    def gids_of(self, scan_numbers: np.ndarray, names: pa.Array) -> np.ndarray:
        """The gid of each (scan number in ``scans``, viewpoint name) pair; −1 where the name is not an
        included viewpoint of that scan (or the scan number is −1).

        One hash lookup of all names at once (Arrow ``index_in``) finds the first viewpoint of that name;
        only names that several scans use (synthetic worlds) are looked up one by one.
        """
        scan_numbers = np.asarray(scan_numbers, dtype=np.int64)
        if self._names is None:
            self._names = pa.array(self.vp_names, pa.string())
        first = pc.index_in(names, value_set=self._names).fill_null(-1).to_numpy(zero_copy_only=False)
        first = first.astype(np.int64)
        hit = (first >= 0) & (scan_numbers >= 0)
        same_scan = hit & (self.vp_scan[np.maximum(first, 0)] == scan_numbers)
        gids = np.where(same_scan, first, -1)
        for i in np.flatnonzero(hit & ~same_scan).tolist():  # the name is also in an earlier scan
            scan = self.scans[int(scan_numbers[i])]
            j = self.graphs[scan].index.get(names[i].as_py())
            gids[i] = -1 if j is None else self.scan_offset[scan] + j
        return np.where((gids >= 0) & self.vp_included[np.maximum(gids, 0)], gids, -1)

    def candidate_views(self, g: int) -> list[int]:
        s = self.cand_start[g]
        return self.edge_view[s : s + self.cand_count[g]].tolist()


class GraphCatalog:
    """The scans a streaming build has met, each loaded once; running and final numbering."""

    def __init__(self, store: GraphStore) -> None:
        self.store = store
        self.graphs: dict[str, NavGraph] = {}
        self.parts: dict[str, ScanPart] = {}
        self.order: list[str] = []  # first-seen
        self._running: GraphIndex | None = None

    def add(self, scans: Iterable[str]) -> None:
        """Load the scans not met yet (those with a connectivity file; others stay unknown)."""
        for scan in sorted(set(scans) - set(self.graphs)):
            if scan in self.store:
                self.graphs[scan] = self.store[scan]
                self.parts[scan] = ScanPart.of(self.graphs[scan])
                self.order.append(scan)
                self._running = None

    def running(self) -> GraphIndex:
        """The index in first-seen order: ids of earlier scans never change as scans are added."""
        if self._running is None:
            self._running = GraphIndex(self.graphs, self.parts, self.order)
        return self._running

    def final(self) -> tuple[GraphIndex, np.ndarray, np.ndarray]:
        """The index in sorted scan order and the maps running vp id → gid, running edge id → edge id.

        The edge map has one extra last entry −1, so that ``edge_map[edges]`` keeps −1 ("no edge").
        """
        running = self.running()
        final = GraphIndex(self.graphs, self.parts)
        vp_map = np.empty(running.num_vps, dtype=np.int32)
        edge_map = np.full(len(running.edge_src) + 1, -1, dtype=np.int32)
        for scan in self.order:
            part = self.parts[scan]
            a, b = running.scan_offset[scan], final.scan_offset[scan]
            vp_map[a : a + len(part.names)] = np.arange(b, b + len(part.names), dtype=np.int32)
            a, b = running.edge_offset[scan], final.edge_offset[scan]
            edge_map[a : a + len(part.src)] = np.arange(b, b + len(part.src), dtype=np.int32)
        return final, vp_map, edge_map
