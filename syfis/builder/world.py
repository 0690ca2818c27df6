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

from syfis.graph import GraphStore, NavGraph


@dataclass(frozen=True)
class ScanPart:
    """One scan's viewpoints and edges with ids local to the scan (edges grouped by source)."""

    scan: str
    names: list[str]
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
        vp_scan, src, dst, heading, elevation, view, cand_start, cand_count = ([] for _ in range(8))
        edges = 0
        for s, scan in enumerate(self.scans):
            part = parts[scan]
            self.scan_offset[scan], self.edge_offset[scan] = len(names), edges
            vp_scan.append(np.full(len(part.names), s, dtype=np.int32))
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
        self.num_vps = len(names)
        self.edge_src = cat(src, np.int64)
        self.edge_dst = cat(dst, np.int64)
        self.edge_heading = cat(heading, np.float64)
        self.edge_elevation = cat(elevation, np.float64)
        self.edge_view = cat(view, np.int64)
        self.cand_start = cat(cand_start, np.int64)
        self.cand_count = cat(cand_count, np.int64)
        keys = self.edge_src * self.num_vps + self.edge_dst
        self._edge_order = np.argsort(keys, kind="stable")
        self._edge_keys = keys[self._edge_order]

    def edge_of(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """Edge ids of (src, dst) pairs, −1 where dst is not a candidate of src."""
        keys = np.asarray(src, dtype=np.int64) * self.num_vps + np.asarray(dst, dtype=np.int64)
        if len(self._edge_keys) == 0:
            return np.full(len(keys), -1, dtype=np.int64)
        pos = np.minimum(np.searchsorted(self._edge_keys, keys), len(self._edge_keys) - 1)
        found = self._edge_keys[pos] == keys
        return np.where(found, self._edge_order[pos], -1)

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
