"""R4R: the joining rule on hand-made graphs, the official record layout, FG chunks, real-data counts."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import run_cli
from connectivity_helpers import write_graph, write_json

from syfis.data.datadir import DataDir
from syfis.derive.fg import fg_r4r_records, shift_chunks
from syfis.derive.r4r import DijkstraGraph, derive_r4r, dump_r4r, read_r2r_for_r4r
from syfis.errors import DataError
from syfis.world.episodes import read_fgr2r
from syfis.world.graph import GraphStore

# S1: a line Z - A1 - a1 - a2 - a3 - Y. The three middle edges sum to exactly 3.0 from A1 but to
# 3.0000000000000004 from a3 (float addition is not associative): the official code sums from the
# first path's goal outwards, so A1 -> a3 joins and a3 -> A1 does not.
W1, W2, W3 = 0.791, 1.898 - 0.791, 3.0000000000000004 - 1.898
S1 = {"Z": (0.0, -5.0, 0.0), "A1": (0.0, 0.0, 0.0), "a1": (0.791, 0.0, 0.0), "a2": (1.898, 0.0, 0.0),
      "a3": (3.0000000000000004, 0.0, 0.0), "Y": (3.0000000000000004, 5.0, 0.0)}
S1_EDGES = [("Z", "A1"), ("A1", "a1"), ("a1", "a2"), ("a2", "a3"), ("a3", "Y")]
# S2: from Q1, R0 is 0.5 mm inside 3 m and T0 0.5 mm beyond it.
S2 = {"Q0": (0.0, -4.0, 0.0), "Q1": (0.0, 0.0, 0.0), "R0": (2.9995, 0.0, 0.0), "R1": (2.9995, 4.0, 0.0),
      "T0": (0.0, 3.0005, 0.0), "T1": (4.5, 3.0005, 0.0)}
S2_EDGES = [("Q0", "Q1"), ("Q1", "R0"), ("R0", "R1"), ("Q1", "T0"), ("T0", "T1")]


def _rec(scan, pid, path, instructions, heading=0.0, distance=5.0):
    return {"distance": distance, "scan": scan, "path_id": pid, "path": path, "heading": heading,
            "instructions": instructions}


P1 = _rec("s1", 11, ["Z", "A1"], ["Walk up. ", "Go on."], heading=0.25)
P2 = _rec("s1", 12, ["a3", "Y"], ["Stop."])
P3 = _rec("s1", 13, ["Y", "a3"], ["Back."])
P4 = _rec("s1", 14, ["A1", "Z"], ["Down."])
P5 = _rec("s2", 15, ["Q0", "Q1"], ["North."], distance=4.0)
P6 = _rec("s2", 16, ["R0", "R1"], ["East."], distance=4.0)
P7 = _rec("s2", 17, ["T0", "T1"], ["Far."], distance=4.5)


@pytest.fixture
def data(tmp_path):
    write_graph(tmp_path / "connectivity", "s1", S1, S1_EDGES)
    write_graph(tmp_path / "connectivity", "s2", S2, S2_EDGES)
    # scans interleaved: R4R groups by scan in order of first appearance
    write_json(tmp_path / "r2r" / "R2R_val_seen.json", [P1, P5, P2, P3, P6, P4, P7])
    return DataDir.open(tmp_path)


def _derive(data, **kw):
    graphs = data.graphs()
    return derive_r4r(read_r2r_for_r4r(data.r2r_file("val_seen"), graphs), graphs, **kw)


def test_float_sums_really_differ_by_direction():
    assert (0 + W1 + W2) + W3 == 3.0
    assert (0 + W3 + W2) + W1 == 3.0000000000000004 > 3.0


def test_joining_rule_by_hand(data):
    result = _derive(data)
    pairs = [(r["first_path_id"], r["second_path_id"]) for r in result.records]
    # first-major over s1 = [P1, P2, P3, P4], then s2 = [P5, P6, P7]; zero gaps join (a path returning to
    # where another starts), A1 -> a3 joins at exactly 3.0 (three hops), a3 -> A1 misses by 4e-16,
    # Q1 -> R0 joins at 2.9995, Q1 -> T0 fails at 3.0005
    assert pairs == [(11, 12), (11, 14), (12, 13), (13, 12), (14, 11), (15, 16)]
    assert result.filtered == {"distance": 16 - 5 + 9 - 1}
    assert [r["path_id"] for r in result.records] == list(range(6))
    first = result.records[0]
    assert first == {
        "path": ["Z", "A1", "a1", "a2", "a3", "Y"],  # P1[:-1] + the three-hop segment + P2[1:]
        "distance": 5.0 + 3.0 + 5.0,
        "instructions": ["Walk up. Stop.", "Go on.Stop."],  # x + y, nothing in between
        "heading": 0.25,
        "path_id": 0,
        "scan": "s1",
        "shortest_path_distance": ((((0 + 5.0) + W1) + W2) + W3) + 5.0,
        "shortest_path": ["Z", "A1", "a1", "a2", "a3", "Y"],
        "first_path_id": 11,
        "second_path_id": 12,
    }
    back = result.records[1]  # P1 then P4: A1 is both the goal and the start; Z -> Z is 0 (an int)
    assert back["path"] == ["Z", "A1", "Z"] and back["distance"] == 10.0
    assert back["shortest_path"] == ["Z"] and back["shortest_path_distance"] == 0
    assert '"shortest_path_distance": 0\n' in dump_r4r(result.records)
    s2 = result.records[5]
    assert s2["path"] == ["Q0", "Q1", "R0", "R1"] and s2["distance"] == 4.0 + 2.9995 + 4.0


def test_clean_join_and_threshold_options(data):
    clean = _derive(data, join=None)
    assert clean.records[0]["instructions"] == ["Walk up. Stop.", "Go on. Stop."]
    wide = _derive(data, distance_threshold=3.001)
    assert (15, 17) in [(r["first_path_id"], r["second_path_id"]) for r in wide.records]
    off = _derive(data, distance_threshold=None)
    assert off.paths == 16 + 9 and not off.filtered


def test_heading_filter(data):
    # P5's last step Q0 -> Q1 points along +y: atan2(4, 0) = pi/2; P6 starts with heading 0
    graphs = data.graphs()
    s2 = [P5, P6, P7]
    tight = derive_r4r(s2, graphs, heading_threshold=1.5)
    assert tight.paths == 0 and tight.filtered == {"distance": 8, "heading": 1}
    loose = derive_r4r(s2, graphs, heading_threshold=math.pi / 2 + 1e-9)
    assert loose.paths == 1 and loose.filtered == {"distance": 8}


def test_equal_paths_are_broken_as_networkx_breaks_them(tmp_path):
    # a unit square: N0 -> N3 through N1 or N2 (both 2 m); networkx keeps the one found first, which
    # follows the file order of the neighbours
    square = {"N0": (0.0, 0.0, 0.0), "N1": (1.0, 0.0, 0.0), "N2": (0.0, 1.0, 0.0), "N3": (1.0, 1.0, 0.0)}
    edges = [("N0", "N1"), ("N0", "N2"), ("N1", "N3"), ("N2", "N3")]
    write_graph(tmp_path / "a", "sq", square, edges)
    swapped = {k: square[k] for k in ("N0", "N2", "N1", "N3")}
    write_graph(tmp_path / "b", "sq", swapped, edges)
    a = DijkstraGraph(GraphStore(tmp_path / "a")["sq"])
    b = DijkstraGraph(GraphStore(tmp_path / "b")["sq"])
    assert a.from_source("N0")[1]["N3"] == ["N0", "N1", "N3"]
    assert b.from_source("N0")[1]["N3"] == ["N0", "N2", "N3"]
    assert a.from_source("N3")[1]["N0"] == ["N3", "N1", "N0"]
    nx = pytest.importorskip("networkx")
    for folder, graph in (("a", a), ("b", b)):
        records = json.loads((tmp_path / folder / "sq_connectivity.json").read_text())
        ref = _networkx_graph(nx, records)
        for source in square:
            assert nx.single_source_dijkstra(ref, source, weight="weight3d") == graph.from_source(source)


def _networkx_graph(nx, records):
    """The official graph_utils.load, on networkx 3 (from_numpy_array replaced from_numpy_matrix)."""
    nodes = np.array([r["image_id"] for r in records])
    matrix = np.array([r["unobstructed"] for r in records])
    mask = [r["included"] for r in records]
    pos = {r["image_id"]: np.array(r["pose"])[[3, 7, 11]] for r in records}
    graph = nx.relabel_nodes(nx.from_numpy_array(matrix[mask][:, mask]), dict(enumerate(nodes[mask])))
    weights = {(u, v): np.linalg.norm(pos[u] - pos[v]) for u, v in graph.edges}
    nx.set_edge_attributes(graph, weights, "weight3d")
    return graph


def test_paths_without_distance_or_off_the_graph_are_refused(data, tmp_path):
    write_json(tmp_path / "bad.json", [{**P1, "distance": None}])
    with pytest.raises(DataError, match="no 'distance'"):
        read_r2r_for_r4r(tmp_path / "bad.json", data.graphs())
    write_json(tmp_path / "bad2.json", [{**P1, "path": ["Z", "a3"]}])
    with pytest.raises(DataError, match="not an edge"):
        read_r2r_for_r4r(tmp_path / "bad2.json", data.graphs())


def test_fg_chunks_shift_onto_the_joined_path():
    # first: 3 viewpoints, chunks (0,1) (1,2); segment of 3 (goal, one between, second's start);
    # second: 4 viewpoints, chunks (0,2) (2,3). Joined: f0 f1 f2 m s0 s1 s2 s3 (8 viewpoints, s0 at 4)
    assert shift_chunks([(0, 1), (1, 2)], [(0, 2), (2, 3)], 3, 3) == [(0, 1), (1, 4), (4, 6), (6, 7)]
    # a zero gap: the segment is the one shared viewpoint
    assert shift_chunks([(0, 2)], [(0, 1)], 3, 1) == [(0, 2), (2, 3)]


def test_cli_writes_the_official_file_and_fg_r4r(data, tmp_path):
    fg = [dict(P1, new_instructions=str([[["walk", "up"]], [["go", "on"]]]), chunk_view=[[[1, 2]], [[1, 2]]]),
          dict(P2, new_instructions=str([[["stop"]]]), chunk_view=[[[1, 2]]])]
    write_json(data.root / "fgr2r" / "FGR2R_val_seen.json", fg)
    out = tmp_path / "out" / "R4R_val_seen.json"
    result = run_cli("derive", "r4r", "--split", "val_seen", "--data-dir", data.root, "--out", out)
    assert result.exit_code == 0, result.output
    assert "9 instructions, 6 paths" in result.output  # 2+2+1+1+2+1
    text = out.read_text()
    assert text == json.dumps(json.loads(text), indent=2, sort_keys=True, separators=(",", ": "))
    assert json.loads(text) == _derive(data).records
    # only P1 -> P2 has FG-R2R on both halves; its chunk [1, 2] on P1 stretches over the segment to a3
    fg_r4r, problems = read_fgr2r(out.with_name("FGR4R_val_seen.json"))
    assert not problems and [ep.path_id for ep in fg_r4r] == ["0"]
    assert fg_r4r[0].chunks == [[(0, 4), (4, 5)], [(0, 4), (4, 5)]]
    assert fg_r4r[0].sub_instructions[1] == [["go", "on"], ["stop"]]


def test_fg_records_skip_halves_without_alignment(data):
    records = _derive(data).records
    fg, _ = read_fgr2r(_write_fg(data))
    out = fg_r4r_records(records, fg, {"11": P1["path"], "12": P2["path"]})
    assert [r["path_id"] for r in out] == [0]
    assert json.loads(json.dumps(out[0]["chunk_view"])) == [[], [[1, 5], [5, 6]]]


def _write_fg(data):
    # P1's first instruction has mismatched counts: the reader drops its chunks, the join gets none
    fg = [dict(P1, new_instructions=str([[["a"], ["b"]], [["go", "on"]]]), chunk_view=[[[1, 2]], [[1, 2]]]),
          dict(P2, new_instructions=str([[["stop"]]]), chunk_view=[[[1, 2]]])]
    return write_json(data.root / "fgr2r" / "FGR2R_val_seen.json", fg)


def test_download_does_not_pretend_to_fetch_derived_sets(tmp_path):
    result = run_cli("download", "r4r", "--to", tmp_path / "d")
    assert result.exit_code == 1 and "syfis derive r4r" in result.output
    assert not (tmp_path / "d").exists()


# --- real data -------------------------------------------------------------------------------------


@pytest.mark.shared_data
@pytest.mark.slow
def test_real_r4r_counts_match_the_official_code(shared_data):
    """The current official generator on the public graphs (not the README's older figures)."""
    data = DataDir.open(shared_data)
    graphs = data.graphs()
    expected = {"train": (233_532, 25_921), "val_seen": (1_035, 115), "val_unseen": (45_234, 5_026)}
    results, records = {}, {}
    for split in expected:
        result = derive_r4r(read_r2r_for_r4r(data.r2r_file(split), graphs), graphs)
        results[split] = (result.instructions, result.paths)
        records[split] = result.records
        assert not result.filtered["unreachable"]
    assert results == expected
    # a pair 0.04 mm beyond 3 m (one hop, so its distance is one pose difference) stays out, one 0.7 mm
    # inside (two hops) is in
    pairs = {(r["first_path_id"], r["second_path_id"]) for r in records["train"]}
    g = graphs["SN83YJsR3w2"]
    r2r = {r["path_id"]: r for r in json.loads(data.r2r_file("train").read_text())}
    gap = float(np.linalg.norm(g.position(r2r[2015]["path"][-1]) - g.position(r2r[4651]["path"][0])))
    assert 3.0 < gap < 3.0001 and g.has_edge(r2r[2015]["path"][-1], r2r[4651]["path"][0])
    assert (2015, 4651) not in pairs and (4145, 3067) in pairs


@pytest.mark.shared_data
@pytest.mark.slow
def test_real_r4r_records_equal_a_networkx_reference(shared_data):
    """Every record and byte of val_seen / val_unseen against the official recipe run on networkx."""
    nx = pytest.importorskip("networkx")
    data = DataDir.open(shared_data)
    graphs = data.graphs()
    for split in ("val_seen", "val_unseen"):
        r2r = json.loads(data.r2r_file(split).read_text())
        expected = []
        for scan in dict.fromkeys(r["scan"] for r in r2r):
            graph = _networkx_graph(nx, json.loads(graphs.path_of(scan).read_text()))
            dist, paths = {}, {}
            for node in graph:
                dist[node], paths[node] = nx.single_source_dijkstra(graph, node, weight="weight3d")
            values = [r for r in r2r if r["scan"] == scan]
            for a in values:
                for b in values:
                    gap = dist[a["path"][-1]][b["path"][0]]
                    if gap > 3.0:
                        continue
                    expected.append({
                        "path": a["path"][:-1] + paths[a["path"][-1]][b["path"][0]] + b["path"][1:],
                        "distance": a["distance"] + gap + b["distance"],
                        "instructions": [x + y for x in a["instructions"] for y in b["instructions"]],
                        "heading": a["heading"], "path_id": len(expected), "scan": scan,
                        "shortest_path_distance": dist[a["path"][0]][b["path"][-1]],
                        "shortest_path": paths[a["path"][0]][b["path"][-1]],
                        "first_path_id": a["path_id"], "second_path_id": b["path_id"],
                    })
        ours = derive_r4r(read_r2r_for_r4r(data.r2r_file(split), graphs), graphs).records
        assert dump_r4r(ours) == dump_r4r(expected), split
