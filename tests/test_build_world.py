"""The build's flat graph index: viewpoint names to gids per scan, and (source, target) to edge ids."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from syfis.builder.world import GraphIndex
from syfis.world.graph import NavGraph


def _two_scans() -> GraphIndex:
    # s1: A, B and a record X that is not an included viewpoint; s2: C, another "A" (synthetic worlds
    # reuse names across scans) and lone D and E. Edges A–B in s1, C–A in s2. Sorted scans: s1 gets gids
    # 0-2, s2 3-6.
    s1 = NavGraph("s1", ["A", "B", "X"], np.array([[0.0, 0, 0], [0, 2, 0], [5, 5, 0]]),
                  {"A": ["B"], "B": ["A"]})
    s2 = NavGraph("s2", ["C", "A", "D", "E"], np.array([[0.0, 0, 0], [2, 0, 0], [0, 9, 0], [9, 0, 0]]),
                  {"C": ["A"], "A": ["C"], "D": [], "E": []})
    return GraphIndex({"s2": s2, "s1": s1})


def test_names_resolve_inside_their_own_scan():
    index = _two_scans()
    assert index.scans == ["s1", "s2"] and index.vp_names == ["A", "B", "X", "C", "A", "D", "E"]
    scans = np.array([0, 1, 1, 0, 1, -1, 0])
    names = pa.array(["A", "A", "C", "X", "B", "A", "nowhere"])
    # s1's A, s2's A (not s1's, found first by name), s2's C; X is only a record; B is not in s2;
    # no scan; an unknown name.
    assert index.gids_of(scans, names).tolist() == [0, 4, 3, -1, -1, -1, -1]


def test_edges_by_table_and_by_search_agree_with_the_candidates():
    index = _two_scans()
    # Edges grouped by source in candidate order: A→B 0, B→A 1, C→A 2, A→C 3 (gids 0→1, 1→0, 3→4, 4→3).
    edges = list(zip(index.edge_src.tolist(), index.edge_dst.tolist(), strict=True))
    assert edges == [(0, 1), (1, 0), (3, 4), (4, 3)]
    src, dst = np.array([0, 1, 3, 4, 0, 1, 0, 2, 5]), np.array([1, 0, 4, 3, 3, 5, 0, 0, 3])
    # then: across scans (A→C at place 3 < the table's width 4, B→D at 5 beyond it), to itself, from the
    # non-included record, from the lone D
    want = [0, 1, 2, 3, -1, -1, -1, -1, -1]
    assert index.edge_of(src, dst).tolist() == want
    assert index._edge_by_search(src, dst).tolist() == want
    assert index.edge_of(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)).tolist() == []
