"""Landmark table, views_needed and the annotations detector (no model needed)."""

from __future__ import annotations

import json
import math

import pytest
from conftest import run_cli
from connectivity_helpers import write_graph, write_json

from syfis.errors import DataError, SyfisError
from syfis.landmarks import LandmarkTable, detect, make_detector, views_needed
from syfis.landmarks.table import parts_dir, write_part
from syfis.world.episodes import Episode
from syfis.world.graph import GraphStore

AREA = 640 * 480


@pytest.fixture
def tiny_graphs(tmp_path):
    # A at the origin; B 2 m north (heading 0 -> level view 12); C 2 m east and 1.5 m lower
    # (heading 90°, elevation -36.9° -> down view 3); B sees A due south (heading 180° -> view 18).
    write_graph(tmp_path / "connectivity", "scanA",
                {"A": (0.0, 0.0, 0.0), "B": (0.0, 2.0, 0.0), "C": (2.0, 0.0, -1.5)},
                [("A", "B"), ("A", "C")])
    return GraphStore(tmp_path / "connectivity")


def test_views_needed_are_candidate_point_ids_and_the_final_agent_view(tiny_graphs):
    ep = Episode("scanA", "1", ["A", "B"], heading=0.0, instructions=["go north"])
    assert views_needed(tiny_graphs, [ep]) == [("scanA", "A", 3), ("scanA", "A", 12), ("scanA", "B", 12),
                                                ("scanA", "B", 18)]
    # Facing east at the start does not change the candidates; the end view is still the move's pointId.
    east = Episode("scanA", "2", ["A", "C"], heading=math.pi / 2, instructions=["go east"])
    assert ("scanA", "C", 3) in views_needed(tiny_graphs, [east])
    # A one-viewpoint path (test split) ends where it starts, looking along its heading (view 12+3).
    assert ("scanA", "A", 15) in views_needed(tiny_graphs, [Episode("scanA", "3", ["A"], math.pi / 2, ["x"])])
    both = views_needed(tiny_graphs, [ep, ep, east])
    assert both == sorted(set(both))


def test_views_needed_names_an_unknown_viewpoint(tiny_graphs):
    with pytest.raises(DataError, match="path_id 9.*viewpoint Z"):
        views_needed(tiny_graphs, [Episode("scanA", "9", ["A", "Z"], 0.0, ["x"])])


def test_table_round_trip_lookup_and_none_versus_empty(tmp_path):
    path = tmp_path / "t.parquet"
    det_id = {"detector": "test", "k": 2}
    write_part(path, det_id, {("s", "v", 3): (("door", "rug"), (0.5, 0.25)), ("s", "v", 4): ((), ())})
    table = LandmarkTable.read(path)
    assert table.detector_id == det_id
    assert len(table) == 2 and table.keys() == [("s", "v", 3), ("s", "v", 4)]
    assert table.lookup("s", "v", 3) == (("door", "rug"), (0.5, 0.25))
    assert table.lookup("s", "v", 4) == ((), ())  # detected, nothing found
    assert table.lookup("s", "v", 5) is None  # never detected


def test_compaction_keeps_the_first_copy_sorts_and_keeps_ragged_and_empty_rows(tmp_path):
    import pyarrow.parquet as pq

    from syfis.landmarks.table import compact

    path, det_id = tmp_path / "t.parquet", {"detector": "x", "k": None}
    write_part(path, det_id, {("s", "v", 9): (("door",), (0.5,)), ("a", "w", 0): ((), ())})
    write_part(path, det_id, {("s", "v", 9): (("rug", "bed"), (0.4, 0.1)),
                              ("s", "v", 2): (("bed", "sofa", "rug"), (0.3, 0.2, 0.1))})
    assert compact(path, det_id) == 3
    assert not parts_dir(path).exists()
    data = pq.read_table(path)
    assert data.column("scan").to_pylist() == ["a", "s", "s"] and data.column("ix").to_pylist() == [0, 2, 9]
    table = LandmarkTable.read(path)
    assert table.lookup("s", "v", 9) == (("door",), (0.5,))  # the earlier part wins
    assert table.lookup("s", "v", 2) == (("bed", "sofa", "rug"), pytest.approx((0.3, 0.2, 0.1)))
    assert table.lookup("a", "w", 0) == ((), ())
    # A later part never overrides the merged file either.
    write_part(path, det_id, {("s", "v", 2): (("window",), (0.9,))})
    assert LandmarkTable.read(path).lookup("s", "v", 2)[0] == ("bed", "sofa", "rug")
    assert compact(path, det_id) == 3 and LandmarkTable.read(path).lookup("s", "v", 2)[0][0] == "bed"


def test_table_from_another_detector_is_an_error(tmp_path):
    path = tmp_path / "t.parquet"
    write_part(path, {"detector": "a", "k": 5}, {("s", "v", 0): (("x",), (1.0,))})
    write_part(path, {"detector": "a", "k": 3}, {("s", "v", 1): (("y",), (1.0,))})
    with pytest.raises(DataError, match=r"different detector: k (3 there, 5|5 there, 3) here"):
        LandmarkTable.read(path)


def test_missing_table_is_a_clear_error(tmp_path):
    with pytest.raises(DataError, match="no landmark table"):
        LandmarkTable.read(tmp_path / "none.parquet")


def _bbox_file(folder, scan, vp, objects):
    return write_json(folder / f"{scan}_{vp}.json", {vp: objects})


def test_annotations_rank_by_largest_box_per_name_with_mapping(tmp_path):
    ann = tmp_path / "bbox"
    _bbox_file(ann, "s", "v", {
        "1": {"name": "coffee#table", "visible_pos": [0, 5], "bbox2d": [[0, 0, 10, 10], [0, 0, 100, 50]]},
        "2": {"name": "chair", "visible_pos": [5], "bbox2d": [[0, 0, 40, 40]]},
        "3": {"name": "chair", "visible_pos": [5], "bbox2d": [[0, 0, 80, 40]]},
        "4": {"name": "remove", "visible_pos": [5], "bbox2d": [[0, 0, 640, 480]]},
        "5": {"name": "painting", "visible_pos": [], "bbox2d": []},
    })
    mapping = tmp_path / "map.tsv"
    mapping.write_text("raw_category\tcategory\ncoffee table\ttable\nremove\t\n")
    det = make_detector("annotations", annotations=ann, mapping=mapping)
    table, counts = detect([("s", "v", 5), ("s", "v", 0), ("s", "v", 1), ("s", "w", 0)], det,
                           tmp_path / "t.parquet", progress=False)
    # Scores are stored as float32.
    assert table.lookup("s", "v", 5) == (("table", "chair"), pytest.approx((5000 / AREA, 3200 / AREA)))
    assert table.lookup("s", "v", 0) == (("table",), pytest.approx((100 / AREA,)))
    assert table.lookup("s", "v", 1) == ((), ())
    assert table.lookup("s", "w", 0) is None
    assert counts["computed"] == 3 and counts["missing annotations"] == 1
    assert counts.examples["missing annotations"] == ["s_w.json"]
    assert table.detector_id["mapping"].startswith("sha256:")


def test_annotations_on_real_reverie_file(shared_data, tmp_path):
    # Hand-checked from 17DRP5sb8fy_8ccf449f….json, view 5: sink 511x330, mirror 337x194, the larger
    # of two baskets 173x85, rug 139x42, the largest of four towels 71x77, light 46x111, …
    det = make_detector("annotations", annotations=shared_data / "reverie_bbox")
    view = ("17DRP5sb8fy", "8ccf449f599a4cd88648e1d0ff39fdd0", 5)
    table, counts = detect([view], det, tmp_path / "t.parquet", progress=False)
    labels, scores = table.lookup(*view)
    assert labels == ("sink", "mirror", "basket", "rug", "towel", "light", "tissue paper", "bottle",
                      "counter", "bath cabinet")
    assert scores[:3] == pytest.approx((168630 / AREA, 65378 / AREA, 14705 / AREA))
    assert list(scores) == sorted(scores, reverse=True)


def test_annotations_cache_is_reused(tmp_path):
    ann = tmp_path / "bbox"
    _bbox_file(ann, "s", "v", {"1": {"name": "bed", "visible_pos": [2], "bbox2d": [[0, 0, 5, 5]]}})
    det = make_detector("annotations", annotations=ann)
    views = [("s", "v", ix) for ix in range(36)]
    _, first = detect(views, det, tmp_path / "t.parquet", progress=False)
    _, second = detect(views, det, tmp_path / "t.parquet", progress=False)
    assert (first["computed"], second["computed"], second["cached"]) == (36, 0, 36)
    assert not parts_dir(tmp_path / "t.parquet").exists()  # merged into the main file


def test_only_views_reads_and_returns_just_those_rows_of_a_bigger_table(tmp_path):
    ann = tmp_path / "bbox"
    _bbox_file(ann, "s", "v", {"1": {"name": "bed", "visible_pos": [2, 3], "bbox2d": [[0, 0, 5, 5]] * 2}})
    det = make_detector("annotations", annotations=ann)
    path = tmp_path / "t.parquet"
    detect([("s", "v", ix) for ix in range(36)], det, path, progress=False)  # the whole viewpoint
    wanted = [("s", "v", 2), ("s", "v", 7)]
    cached, counts = detect(wanted, det, path, progress=False, only_views=True)
    assert sorted(cached.rows) == wanted and dict(counts) == {"needed": 2, "cached": 2, "computed": 0}
    assert cached.lookup("s", "v", 2)[0] == ("bed",) and cached.lookup("s", "v", 7) == ((), ())
    _bbox_file(ann, "s", "w", {"1": {"name": "sofa", "visible_pos": [0], "bbox2d": [[0, 0, 5, 5]]}})
    fresh, counts = detect([("s", "v", 3), ("s", "w", 0)], det, path, progress=False, only_views=True)
    assert sorted(fresh.rows) == [("s", "v", 3), ("s", "w", 0)]  # the new view is read back alone too
    assert counts["computed"] == 1 and len(LandmarkTable.read(path)) == 37  # the file keeps every row


def test_malformed_annotation_file_names_the_object(tmp_path):
    ann = tmp_path / "bbox"
    _bbox_file(ann, "s", "v", {"7": {"name": "bed", "visible_pos": [2, 3], "bbox2d": [[0, 0, 5, 5]]}})
    det = make_detector("annotations", annotations=ann)
    with pytest.raises(DataError, match="object 7"):
        detect([("s", "v", 2)], det, tmp_path / "t.parquet", progress=False)


def test_unknown_detector_suggests_a_name():
    with pytest.raises(SyfisError, match="did you mean clip"):
        make_detector("clips")


def test_cli_annotations_summary(tmp_path):
    data = tmp_path / "data"
    write_graph(data / "connectivity", "scanA", {"A": (0.0, 0.0, 0.0), "B": (0.0, 2.0, 0.0)}, [("A", "B")])
    write_json(data / "r2r" / "R2R_train.json", [{"scan": "scanA", "path_id": 1, "path": ["A", "B"],
                                                   "heading": 0.0, "instructions": ["go"], "distance": 2.0}])
    _bbox_file(data / "reverie_bbox", "scanA", "A",
               {"1": {"name": "door", "visible_pos": [12], "bbox2d": [[0, 0, 64, 48]]}})
    table = tmp_path / "ann.parquet"
    result = run_cli("landmarks", "--data-dir", data, "--split", "train", "--detector", "annotations",
                     "--table", table, "--no-progress")
    assert result.exit_code == 0, result.output
    assert "views needed" in result.output and "missing annotations" in result.output
    assert LandmarkTable.read(table).lookup("scanA", "A", 12) == (("door",), pytest.approx((0.01,)))
    meta = json.dumps(LandmarkTable.read(table).detector_id)
    assert "reverie_bbox" in meta
