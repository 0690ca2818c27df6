"""Navigation metrics against values computed by hand on a small graph, and on real R2R val_unseen."""

from __future__ import annotations

import heapq
import json
import math

import numpy as np
import pytest

from syfis.errors import DataError
from syfis.navigation.metrics import score_predictions, score_predictions_file, score_trajectory
from syfis.world.episodes import Episode, read_episodes
from syfis.world.graph import GraphStore, NavGraph


@pytest.fixture
def line_graph() -> NavGraph:
    """A(y=0) - B(y=2) - C(y=5) - D(y=9) on a line, and E one metre off C (x=1): d(E, D) = 5 on the graph."""
    ids = ["A", "B", "C", "D", "E"]
    positions = np.array([[0, 0, 0], [0, 2, 0], [0, 5, 0], [0, 9, 0], [1, 5, 0]], dtype=float)
    edges = [("A", "B"), ("B", "C"), ("C", "D"), ("C", "E")]
    neighbors: dict[str, list[str]] = {vp: [] for vp in ids}
    for a, b in edges:
        neighbors[a].append(b)
        neighbors[b].append(a)
    return NavGraph("line", ids, positions, neighbors)


REFERENCE = ["A", "B", "C", "D"]


def test_exact_path_scores_one(line_graph):
    s = score_trajectory(line_graph, REFERENCE, ["A", "B", "B", "C", "D"])  # a turn in place at B
    assert (s.NE, s.SR, s.SPL, s.OSR, s.nDTW, s.sDTW, s.CLS) == (0, 1, 1, 1, 1, 1, 1)
    assert s.path_length == 9 and s.steps == 3


def test_stop_short(line_graph):
    s = score_trajectory(line_graph, REFERENCE, ["A", "B", "C"])
    assert pytest.approx(4.0) == s.NE
    assert (s.SR, s.OSR, s.SPL, s.sDTW) == (0, 0, 0, 0)
    # DTW aligns A-A, B-B, C-C, D-C (4 m)
    assert s.nDTW == pytest.approx(math.exp(-4 / (4 * 3)))
    pc = (3 + math.exp(-4 / 3)) / 4
    epl = pc * 9
    assert pytest.approx(pc * epl / (epl + abs(epl - 5))) == s.CLS


def test_detour_success_uses_graph_distances(line_graph):
    s = score_trajectory(line_graph, REFERENCE, ["A", "B", "C", "E", "C", "D"])
    assert s.SR == 1 and s.NE == 0
    assert s.path_length == pytest.approx(11.0)
    assert pytest.approx(9 / 11) == s.SPL
    assert s.nDTW == pytest.approx(math.exp(-1 / 12))  # only C-E costs 1 m
    assert s.sDTW == pytest.approx(math.exp(-1 / 12))
    assert pytest.approx(9 / 11) == s.CLS  # full coverage, EPL 9, length 11
    stop_at_e = score_trajectory(line_graph, REFERENCE, ["A", "B", "C", "E"])
    assert pytest.approx(5.0) == stop_at_e.NE  # graph distance E-C-D, not the straight line (4.12)


def test_oracle_success(line_graph):
    s = score_trajectory(line_graph, REFERENCE, ["A", "B", "C", "D", "C", "B"])
    assert pytest.approx(7.0) == s.NE
    assert (s.SR, s.OSR, s.SPL) == (0, 1, 0)


def test_stay_at_start(line_graph):
    s = score_trajectory(line_graph, REFERENCE, ["A"])
    assert s.NE == 9 and s.SR == 0 and s.path_length == 0
    assert s.nDTW == pytest.approx(math.exp(-(0 + 2 + 5 + 9) / 12))
    pc = (1 + math.exp(-2 / 3) + math.exp(-5 / 3) + math.exp(-3)) / 4
    assert pytest.approx(pc / 2) == s.CLS  # EPL / (EPL + EPL)


def _episodes():
    return [Episode("line", "7", REFERENCE, 0.0, ["go", "walk"])]


def test_score_predictions_means_and_errors(line_graph):
    preds = [
        {"instr_id": "7_0", "trajectory": [["A", 0, 0], ["B", 0, 0], ["C", 0, 0], ["D", 0, 0]]},
        {"instr_id": "7_1", "trajectory": [["A", 0, 0]]},
    ]
    means, rows = score_predictions(preds, _episodes(), {"line": line_graph})
    assert [r.instr_id for r in rows] == ["7_0", "7_1"]
    assert means["SR"] == 0.5 and means["NE"] == pytest.approx(4.5) and means["episodes"] == 2
    with pytest.raises(DataError, match="not in the split.*9_0"):
        score_predictions(
            preds + [{"instr_id": "9_0", "trajectory": [["A", 0, 0]]}], _episodes(), {"line": line_graph}
        )
    with pytest.raises(DataError, match="1 instruction.*no prediction: 7_1"):
        score_predictions(preds[:1], _episodes(), {"line": line_graph})
    with pytest.raises(DataError, match="duplicate instr_id"):
        score_predictions(preds + preds[:1], _episodes(), {"line": line_graph})
    with pytest.raises(DataError, match="starts at B"):
        score_predictions(
            [preds[0], {"instr_id": "7_1", "trajectory": [["B", 0, 0]]}], _episodes(), {"line": line_graph}
        )
    with pytest.raises(DataError, match="Z is not an included viewpoint"):
        score_predictions(
            [preds[0], {"instr_id": "7_1", "trajectory": [["A", 0, 0], ["Z", 0, 0]]}],
            _episodes(),
            {"line": line_graph},
        )
    with pytest.raises(DataError, match="needs 'instr_id' and 'trajectory'"):
        score_predictions([{"instr_id": "7_0"}], _episodes(), {"line": line_graph})


@pytest.fixture(scope="module")
def val_unseen(shared_data):
    episodes = read_episodes(shared_data / "r2r" / "R2R_val_unseen.json")
    graphs = GraphStore(shared_data / "connectivity")
    return episodes, graphs


def _dijkstra(graph: NavGraph, source: str) -> dict[str, float]:
    """Independent of the graph's Floyd-Warshall: heap Dijkstra over undirected edges."""
    adj: dict[str, set[str]] = {vp: set() for vp in graph.neighbors}
    for a, nbs in graph.neighbors.items():
        for b in nbs:
            adj[a].add(b)
            adj[b].add(a)
    dist = {source: 0.0}
    heap = [(0.0, source)]
    while heap:
        d, a = heapq.heappop(heap)
        if d > dist[a]:
            continue
        for b in adj[a]:
            nd = d + float(np.linalg.norm(graph.position(a) - graph.position(b)))
            if nd < dist.get(b, math.inf):
                dist[b] = nd
                heapq.heappush(heap, (nd, b))
    return dist


def _predictions(episodes, trajectory_of):
    return [
        {"instr_id": ep.instr_id(j), "trajectory": [[vp, 0.0, 0.0] for vp in trajectory_of(ep)]}
        for ep in episodes
        for j in range(len(ep.instructions))
    ]


def test_real_shortest_paths_score_perfectly(val_unseen, tmp_path):
    episodes, graphs = val_unseen
    preds = _predictions(episodes, lambda ep: graphs[ep.scan].shortest_path(ep.path[0], ep.path[-1]))
    file = tmp_path / "pred.json"
    file.write_text(json.dumps(preds))
    means, rows = score_predictions_file(file, episodes, graphs)
    assert len(rows) == 2349
    assert means["SR"] == 1 and means["NE"] == 0 and means["OSR"] == 1
    assert means["SPL"] == pytest.approx(1.0, abs=1e-12)
    # nDTW/CLS compare with the R2R path itself; 8 of the 783 R2R paths are not the graph's shortest
    # path (they are up to 3.7 m longer), everywhere else the shortest path *is* the reference.
    by_id = {ep.instr_id(j): ep for ep in episodes for j in range(len(ep.instructions))}

    def is_shortest(ep):
        return graphs[ep.scan].shortest_path(ep.path[0], ep.path[-1]) == ep.path

    same = [r for r in rows if is_shortest(by_id[r.instr_id])]
    assert len(same) == 2349 - 8 * 3
    assert all(r.nDTW == 1 and r.sDTW == 1 and pytest.approx(1.0) == r.CLS for r in same)
    assert means["nDTW"] > 0.99


def test_real_reference_paths_score_perfectly(val_unseen):
    episodes, graphs = val_unseen
    means, rows = score_predictions(_predictions(episodes, lambda ep: ep.path), episodes, graphs)
    assert means["SR"] == 1 and means["NE"] == 0
    assert means["nDTW"] == 1 and means["sDTW"] == 1 and means["CLS"] == pytest.approx(1.0)
    assert sum(r.SPL < 1 - 1e-9 for r in rows) == 8 * 3  # the 8 paths longer than the shortest


def test_real_stay_at_start(val_unseen):
    episodes, graphs = val_unseen
    means, _ = score_predictions(_predictions(episodes, lambda ep: ep.path[:1]), episodes, graphs)
    ne, ndtw = [], []
    for ep in episodes:
        dist = _dijkstra(graphs[ep.scan], ep.path[0])
        for _ in ep.instructions:
            ne.append(dist[ep.path[-1]])
            # DTW of a one-viewpoint query matches every reference viewpoint to the start
            ndtw.append(math.exp(-sum(dist[r] for r in ep.path) / (len(ep.path) * 3)))
    assert means["NE"] == pytest.approx(np.mean(ne), rel=1e-9)
    assert means["SR"] == pytest.approx(np.mean(np.array(ne) < 3))
    assert means["OSR"] == means["SR"] and means["SPL"] == means["SR"]
    assert means["nDTW"] == pytest.approx(np.mean(ndtw), rel=1e-9)


def _graph_with_island(line_graph: NavGraph) -> NavGraph:
    """The line graph plus F, an included viewpoint with no edge."""
    ids = [*line_graph.ids, "F"]
    positions = np.vstack([line_graph.positions, [[5, 5, 0]]])
    return NavGraph("line", ids, positions, {**line_graph.neighbors, "F": []})


def test_teleports_and_edgeless_viewpoints_are_refused(line_graph, tmp_path):
    graphs = {"line": _graph_with_island(line_graph)}
    good = {"instr_id": "7_1", "trajectory": [["A", 0, 0]]}
    teleport = [{"instr_id": "7_0", "trajectory": [["A", 0, 0], ["D", 0, 0]]}, good]
    with pytest.raises(DataError, match=r"instr_id 7_0 step 1.*A -> D is not an edge of scan line"):
        score_predictions(teleport, _episodes(), graphs)
    island = [{"instr_id": "7_0", "trajectory": [["A", 0, 0], ["B", 0, 0], ["F", 0, 0]]}, good]
    with pytest.raises(DataError, match=r"instr_id 7_0 step 2.*viewpoint F has no navigable edge"):
        score_predictions(island, _episodes(), graphs)
    # turns in place (repeats) and walking back along edges stay allowed; hand-computed scores:
    # 7_0 = A B B C E C D: length 2 + 3 + 1 + 1 + 4 = 11, SPL 9/11, nDTW exp(-1/12); 7_1 stays at A
    valid = [
        {"instr_id": "7_0", "trajectory": [[v, 0, 0] for v in ["A", "B", "B", "C", "E", "C", "D"]]},
        good,
    ]
    means, _ = score_predictions(valid, _episodes(), graphs)
    assert abs(means["SPL"] - (9 / 11) / 2) < 1e-9
    assert abs(means["NE"] - 4.5) < 1e-9
    assert abs(means["nDTW"] - (math.exp(-1 / 12) + math.exp(-16 / 12)) / 2) < 1e-9
    assert abs(means["path_length"] - 5.5) < 1e-9


def test_json_outputs_never_hold_infinity_or_nan():
    from syfis.io.jsonio import dumps_finite

    assert dumps_finite({"NE": math.inf, "x": [math.nan, 1.5]}) == '{"NE": null, "x": [null, 1.5]}'
    json.loads(dumps_finite({"a": float("inf")}), parse_constant=lambda c: pytest.fail(c))
