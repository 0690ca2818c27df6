"""Readers report every problem with the file, the record and the reason."""

from __future__ import annotations

import json
import math

import pytest
from connectivity_helpers import connectivity_records, write_graph, write_json

from syfis.errors import DataError, ProblemSink
from syfis.world.episodes import check_distances, check_episodes_against_graphs, read_episodes, read_fgr2r
from syfis.world.graph import GraphStore, load_graph

POS = {"a": (0.0, 0.0, 0.0), "b": (3.0, 4.0, 0.0), "c": (3.0, 8.0, 0.0)}
EDGES = [("a", "b"), ("b", "c")]


def r2r_record(path_id=1, scan="house", path=("a", "b", "c"), distance=9.0, **extra):
    rec = {"distance": distance, "scan": scan, "path_id": path_id, "path": list(path),
           "heading": 1.0, "instructions": ["Walk ahead.", "Go to c.", "Head to c."]}
    rec.update(extra)
    return rec


def test_truncated_connectivity_json_names_file_and_position(tmp_path):
    path = write_graph(tmp_path, "house", POS, EDGES)
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    with pytest.raises(DataError) as err:
        load_graph(path)
    p = err.value.problem
    assert p.file == str(path) and p.record.startswith("line 1 column ") and "malformed JSON" in p.reason
    sink = ProblemSink(strict=False)
    assert load_graph(path, sink) is None and sink.problems == [p]


def test_pose_of_fifteen_numbers(tmp_path):
    records = connectivity_records(POS, EDGES)
    records[1]["pose"] = records[1]["pose"][:15]
    path = write_json(tmp_path / "house_connectivity.json", records)
    pattern = r"record 1 \(b\)\]: 'pose' must be 16 finite numbers .* got 15 values"
    with pytest.raises(DataError, match=pattern):
        load_graph(path)


@pytest.mark.parametrize("value", [True, "1.0", None, float("nan"), float("inf")])
def test_pose_with_a_value_that_is_not_a_finite_number(tmp_path, value):
    records = connectivity_records(POS, EDGES)
    records[2]["pose"][7] = value  # JSON: true, "1.0", null, NaN, Infinity
    path = write_json(tmp_path / "house_connectivity.json", records)
    pattern = r"record 2 \(c\)\]: 'pose' must be 16 finite numbers .* got 16 values"
    with pytest.raises(DataError, match=pattern):
        load_graph(path)
    records[2]["pose"][7] = 8  # an integer is a number
    assert load_graph(write_json(tmp_path / "house_connectivity.json", records)).position("c")[1] == 8.0


def test_every_bad_record_is_listed_by_a_lenient_sink(tmp_path):
    records = connectivity_records(POS, EDGES)
    records[0]["unobstructed"] = [False, True]          # wrong length
    records[2]["included"] = "yes"
    records[1]["image_id"] = "a"                         # duplicate id
    path = write_json(tmp_path / "house_connectivity.json", records)
    sink = ProblemSink(strict=False)
    assert load_graph(path, sink) is None
    reasons = {(p.record, p.reason) for p in sink.problems}
    assert ("record 0 (a)", "'unobstructed' must be a list of 3 booleans (one per record)") in reasons
    assert ("record 2 (c)", "'included' must be true or false") in reasons
    assert ("record 1 (a)", "duplicate 'image_id'") in reasons


def test_connectivity_file_name_must_carry_the_scan(tmp_path):
    path = write_json(tmp_path / "house.json", connectivity_records(POS, EDGES))
    with pytest.raises(DataError, match="_connectivity.json"):
        load_graph(path)


@pytest.mark.parametrize(("change", "record", "reason"), [
    ({"path": []}, "record 0 (path_id 1)", "empty 'path'"),
    ({"instructions": []}, "record 0 (path_id 1)", "empty instruction list"),
    ({"instructions": ["ok", "  "]}, "record 0 (path_id 1) instruction 1", "empty instruction text"),
    ({"heading": "north"}, "record 0 (path_id 1)", "'heading' must be a finite number (radians)"),
    ({"scan": None}, "record 0 (path_id 1)", "missing or non-string 'scan'"),
    ({"path": ["a", 3]}, "record 0 (path_id 1)", "'path' must be a list of viewpoint ids"),
])
def test_episode_record_problems(tmp_path, change, record, reason):
    path = write_json(tmp_path / "R2R_x.json", [r2r_record(**change)])
    with pytest.raises(DataError) as err:
        read_episodes(path)
    assert (err.value.problem.file, err.value.problem.record, err.value.problem.reason) == \
        (str(path), record, reason)


def test_lenient_read_keeps_good_episodes_and_lists_bad_ones(tmp_path):
    path = write_json(tmp_path / "R2R_x.json", [r2r_record(1), r2r_record(2, path=[]), "junk"])
    sink = ProblemSink(strict=False)
    episodes = read_episodes(path, sink)
    assert [ep.path_id for ep in episodes] == ["1"]
    assert [p.record for p in sink.problems] == ["record 1 (path_id 2)", "record 2"]
    assert episodes[0].instr_ids == ["1_0", "1_1", "1_2"]


def test_paths_are_checked_against_the_graphs(tmp_path):
    write_graph(tmp_path / "connectivity", "house", POS, EDGES)
    graphs = GraphStore(tmp_path / "connectivity")
    eps = read_episodes(write_json(tmp_path / "R2R_x.json", [
        r2r_record(1),
        r2r_record(2, scan="mansion"),
        r2r_record(3, path=["a", "zz", "c"]),
        r2r_record(4, path=["a", "c"]),
    ]))
    sink = ProblemSink(strict=False)
    check_episodes_against_graphs(eps, graphs, "R2R_x.json", sink)
    got = [(p.record, p.reason) for p in sink.problems]
    assert got == [
        ("path_id 2", "unknown scan 'mansion' (no connectivity/mansion_connectivity.json)"),
        ("path_id 3", "path[1] zz is not a viewpoint of scan house"),
        ("path_id 4 step 0", "a -> c is not an edge of scan house"),
    ]


def test_recorded_distance_must_match_the_path_length(tmp_path):
    write_graph(tmp_path / "connectivity", "house", POS, EDGES)
    graphs = GraphStore(tmp_path / "connectivity")
    eps = read_episodes(write_json(tmp_path / "R2R_x.json", [
        r2r_record(1, distance=9.003), r2r_record(2, distance=10.0),
        r2r_record(3, path=["a"], distance=None)]))
    sink = ProblemSink(strict=True)  # distance mismatches are warnings: never raised
    check_distances(eps, graphs, "R2R_x.json", sink)
    assert [(p.record, p.severity) for p in sink.problems] == [("path_id 2", "warning")]
    assert "10.000 m but the path is 9.000 m" in sink.problems[0].reason


def test_fgr2r_chunks_are_zero_based_and_mismatches_are_counted_skips(tmp_path):
    rec = r2r_record(7, instructions=["walk to b then to c", "go to c"])
    rec["new_instructions"] = repr([[["walk", "to", "b"], ["then", "to", "c"]], [["go", "to", "c"]]])
    rec["chunk_view"] = [[[1, 2], [2, 3]], [[1, 3], [3, 3]]]  # second: 1 sub-instruction, 2 chunks
    bad_literal = r2r_record(8, new_instructions="[[oops", chunk_view=[])
    path = tmp_path / "FGR2R_x.json"
    path.write_text(json.dumps([rec, bad_literal]))
    episodes, problems = read_fgr2r(path)
    assert len(episodes) == 1
    ep = episodes[0]
    assert ep.chunks[0] == [(0, 1), (1, 2)]
    assert ep.sub_instructions[0] == [["walk", "to", "b"], ["then", "to", "c"]]
    assert ep.chunks[1] == [] and ep.sub_instructions[1] == []
    by_record = {p.record: p for p in problems}
    skip = by_record["record 0 (path_id 7) instruction 1"]
    assert skip.severity == "warning" and "1 sub-instructions but 2 chunks" in skip.reason
    assert by_record["record 1 (path_id 8)"].severity == "error"


@pytest.mark.shared_data
def test_real_fgr2r_val_seen(shared_data):
    episodes, problems = read_fgr2r(shared_data / "fgr2r" / "FGR2R_val_seen.json")
    assert len(episodes) == 340
    assert sum(len(s) for ep in episodes for s in ep.sub_instructions) == 3775
    # path_id 757 has 4 instructions but 3 sub-instruction lists: one counted skip.
    assert [(p.severity, "757" in p.record) for p in problems] == [("warning", True)]
    for ep in episodes:
        for chunks in ep.chunks:
            for start, end in chunks:
                assert 0 <= start <= end < len(ep.path)
            if chunks:
                assert chunks[0][0] == 0 and chunks[-1][1] == len(ep.path) - 1
    assert not math.isnan(episodes[0].heading)
