"""The graphs of a build as flat arrays: global viewpoint ids, directed edges, candidate lists.

Millions of steps are looked up with ``np.searchsorted`` on these arrays instead of per-step
Python calls; everything is derived from ``NavGraph.candidates`` so the geometry is the graph's.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from syfis.graph import GraphStore, NavGraph


class GraphIndex:
    """Scans of a build with one integer id (``gid``) per viewpoint and one per directed edge.

    Edges are grouped by source in ``NavGraph.candidates`` order (file order), so
    ``cand_start[g] : cand_start[g] + cand_count[g]`` are the candidates of viewpoint ``g``.
    """

    def __init__(self, graphs: dict[str, NavGraph]) -> None:
        self.scans = sorted(graphs)
        self.graphs = graphs
        self.scan_offset: dict[str, int] = {}
        names: list[str] = []
        scan_of: list[int] = []
        for s, scan in enumerate(self.scans):
            self.scan_offset[scan] = len(names)
            names.extend(graphs[scan].ids)
            scan_of.extend([s] * len(graphs[scan].ids))
        self.vp_names = names
        self.vp_scan = np.array(scan_of, dtype=np.int32)
        self.num_vps = len(names)
        src, dst, heading, elevation, view = [], [], [], [], []
        cand_start = np.zeros(self.num_vps, dtype=np.int64)
        cand_count = np.zeros(self.num_vps, dtype=np.int64)
        for scan in self.scans:
            graph, off = graphs[scan], self.scan_offset[scan]
            for vp in graph.viewpoints:
                g = off + graph.index[vp]
                cands = graph.candidates(vp)
                cand_start[g] = len(src)
                cand_count[g] = len(cands)
                for c in cands:
                    src.append(g)
                    dst.append(off + graph.index[c.viewpoint])
                    heading.append(c.heading)
                    elevation.append(c.elevation)
                    view.append(c.point_id)
        self.edge_src = np.array(src, dtype=np.int64)
        self.edge_dst = np.array(dst, dtype=np.int64)
        self.edge_heading = np.array(heading, dtype=np.float64)
        self.edge_elevation = np.array(elevation, dtype=np.float64)
        self.edge_view = np.array(view, dtype=np.int64)
        self.cand_start = cand_start
        self.cand_count = cand_count
        keys = self.edge_src * self.num_vps + self.edge_dst
        self._edge_order = np.argsort(keys, kind="stable")
        self._edge_keys = keys[self._edge_order]

    @classmethod
    def load(cls, store: GraphStore, scans: Iterable[str]) -> GraphIndex:
        return cls({scan: store[scan] for scan in sorted(set(scans))})

    def gid(self, scan: str, viewpoint: str) -> int:
        return self.scan_offset[scan] + self.graphs[scan].index[viewpoint]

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
