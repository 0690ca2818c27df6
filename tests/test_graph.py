"""Navigation graphs: edges, candidates with pointIds, agent views, shortest paths; hand-computed values
on small constructed graphs, and the real R2R train paths when ../shared/data is present."""

from __future__ import annotations

import math

import numpy as np
import pytest
from connectivity_helpers import write_graph

from syfis.world import geometry
from syfis.world.episodes import read_episodes
from syfis.world.graph import GraphStore, agent_views, load_graph

deg = math.radians
S355 = (2 * math.sin(deg(355)), 2 * math.cos(deg(355)), 0.0)

STAR = {
    "C": (0.0, 0.0, 0.0),
    "N": (0.0, 2.0, 0.0),       # heading 0°, level      -> view 12
    "E": (2.0, 0.0, 0.0),       # heading 90°            -> view 15
    "NW": S355,                 # heading 355°           -> column 0, view 12 (not column 11)
    "UP": (0.0, -3.0, 3.0),     # heading 180°, up 45°   -> view 30
    "DOWN": (-3.0, 0.0, -3.0),  # heading 270°, down 45° -> view 9
    "X": (5.0, 5.0, 0.0),       # excluded
    "Z": (9.0, 9.0, 0.0),       # included, no edges
}
STAR_EDGES = [("C", "N"), ("C", "E"), ("C", "NW"), ("C", "UP"), ("C", "DOWN"), ("C", "X")]

CHAIN = {"A": (0.0, 0.0, 0.0), "B": (1.0, 0.0, 0.0), "C": (2.0, 0.0, 0.0), "D": (3.0, 0.0, 0.0),
         "X": (1.5, 3.0, 0.0), "Q": (10.0, 10.0, 0.0)}
CHAIN_EDGES = [("A", "B"), ("B", "C"), ("C", "D"), ("A", "X"), ("X", "D")]


@pytest.fixture
def star(tmp_path):
    return load_graph(write_graph(tmp_path, "star", STAR, STAR_EDGES, excluded=("X",)))


@pytest.fixture
def chain(tmp_path):
    return load_graph(write_graph(tmp_path, "chain", CHAIN, CHAIN_EDGES))


def test_positions_come_from_the_pose_translation(star):
    np.testing.assert_allclose(star.position("UP"), [0.0, -3.0, 3.0])
    assert star.scan == "star"
    assert star.ids == list(STAR)


def test_edges_need_unobstructed_and_both_ends_included(star):
    assert star.has_edge("C", "N") and star.has_edge("N", "C")
    assert not star.has_edge("C", "X")  # X is excluded
    assert "X" not in star and "X" in star.index
    assert not star.has_edge("N", "E")
    assert star.viewpoints == ["C", "N", "E", "NW", "UP", "DOWN", "Z"]
    assert star.edge_length("C", "UP") == pytest.approx(math.sqrt(18))


def test_candidates_with_hand_computed_geometry_in_file_order(star):
    cands = star.candidates("C")
    assert [c.viewpoint for c in cands] == ["N", "E", "NW", "UP", "DOWN"]
    by_vp = {c.viewpoint: c for c in cands}
    expected = {  # heading°, elevation°, distance m, pointId
        "N": (0.0, 0.0, 2.0, 12),
        "E": (90.0, 0.0, 2.0, 15),
        "NW": (-5.0, 0.0, 2.0, 12),
        "UP": (180.0, 45.0, math.sqrt(18), 30),
        "DOWN": (-90.0, -45.0, math.sqrt(18), 9),
    }
    for vp, (h, e, dist, pid) in expected.items():
        c = by_vp[vp]
        assert math.degrees(geometry.wrap_angle(c.heading - deg(h))) == pytest.approx(0.0, abs=1e-4), vp
        assert math.degrees(c.elevation) == pytest.approx(e, abs=1e-4), vp
        assert c.distance == pytest.approx(dist), vp
        assert c.point_id == pid, vp
    assert star.candidate("C", "E").point_id == 15
    with pytest.raises(KeyError):
        star.candidate("C", "X")
    assert star.candidates("Z") == []


def test_relative_heading_of_candidates(star):
    # Agent at C facing 180° (view 18): DOWN (270°) is +90°, N (0°) is +180° (never -180°).
    assert math.degrees(star.candidate("C", "DOWN").rel_heading(18)) == pytest.approx(90.0, abs=1e-4)
    assert math.degrees(star.candidate("C", "N").rel_heading(18)) == pytest.approx(180.0, abs=1e-4)
    # Facing 330° (view 23): NW at 355° is 25° to the right, E at 90° is 120° to the right.
    assert math.degrees(star.candidate("C", "NW").rel_heading(23)) == pytest.approx(25.0, abs=1e-4)
    assert math.degrees(star.candidate("C", "E").rel_heading(23)) == pytest.approx(120.0, abs=1e-4)


def test_agent_view_rounds_at_the_start_then_follows_point_ids(star):
    # Start at N with heading 100° -> round(3.33) = column 3 -> view 15; N->C heads 180° -> 18;
    # C->DOWN heads 270°, 45° down -> view 9.
    assert agent_views(star, ["N", "C", "DOWN"], deg(100)) == [15, 18, 9]
    # 46° rounds to column 2 (floor would give 1); C->UP is 180°, 45° up -> view 30.
    assert agent_views(star, ["C", "UP"], deg(46)) == [14, 30]
    assert agent_views(star, ["C"], deg(350)) == [12]


def test_metric_shortest_paths_prefer_length_over_hops(chain):
    assert chain.shortest_path("A", "D") == ["A", "B", "C", "D"]  # 3 m in 3 hops beats 6.7 m in 2
    assert chain.distance("A", "D") == pytest.approx(3.0)
    assert chain.shortest_path("X", "C") == ["X", "D", "C"]
    assert chain.distance("X", "C") == pytest.approx(math.hypot(1.5, 3.0) + 1.0)
    assert chain.shortest_path("D", "A") == ["D", "C", "B", "A"]
    assert chain.shortest_path("B", "B") == ["B"]
    np.testing.assert_allclose(chain.distances_from("A")[:5], [0.0, 1.0, 2.0, 3.0, math.hypot(1.5, 3.0)])
    assert chain.path_length(["A", "X", "D"]) == pytest.approx(2 * math.hypot(1.5, 3.0))
    assert math.isinf(chain.distance("A", "Q"))
    with pytest.raises(ValueError, match="unreachable"):
        chain.shortest_path("A", "Q")


def test_graph_store_is_lazy_and_lists_scans(tmp_path):
    write_graph(tmp_path, "chain", CHAIN, CHAIN_EDGES)
    write_graph(tmp_path, "star", STAR, STAR_EDGES)
    store = GraphStore(tmp_path)
    assert store.scans() == ["chain", "star"]
    assert "star" in store and "nope" not in store
    assert store["chain"] is store["chain"]


@pytest.mark.shared_data
def test_every_r2r_train_step_is_a_candidate_and_distances_match(shared_data):
    graphs = GraphStore(shared_data / "connectivity")
    episodes = read_episodes(shared_data / "r2r" / "R2R_train.json")
    assert len(episodes) == 4675
    steps = 0
    for ep in episodes:
        graph = graphs[ep.scan]
        for a, b in zip(ep.path, ep.path[1:], strict=False):
            assert graph.has_edge(a, b), (ep.path_id, a, b)
            assert b in {c.viewpoint for c in graph.candidates(a)}, (ep.path_id, a, b)
            steps += 1
        assert graph.path_length(ep.path) == pytest.approx(ep.distance, abs=0.005), ep.path_id
        views = agent_views(graph, ep.path, ep.heading)
        assert len(views) == len(ep.path) and all(0 <= v < 36 for v in views)
    assert steps > 4675 * 3
