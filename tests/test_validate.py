"""`syfis validate`: a clean data dir passes; each kind of corruption gives a specific error naming
the file and the record; the real data passes with 0 errors."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli
from connectivity_helpers import connectivity_records, write_graph, write_json

from syfis.data.validate import validate_data_dir
from syfis.features.stores import write_hdf5_features

HOUSE = {"a": (0.0, 0.0, 0.0), "b": (3.0, 4.0, 0.0), "c": (3.0, 8.0, 0.0), "d": (3.0, 8.0, 3.0)}
HOUSE_EDGES = [("a", "b"), ("b", "c"), ("c", "d")]
FLAT = {"p": (0.0, 0.0, 0.0), "q": (0.0, 2.0, 0.0)}


def episode(path_id, scan="house", path=("a", "b", "c"), distance=9.0, **extra):
    rec = {"distance": distance, "scan": scan, "path_id": path_id, "path": list(path), "heading": 0.5,
           "instructions": ["Walk to the hall.", "Go to c.", "Walk ahead and stop."]}
    rec.update(extra)
    return rec


@pytest.fixture(scope="module")
def clean_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data")
    write_graph(root / "connectivity", "house", HOUSE, HOUSE_EDGES)
    write_graph(root / "connectivity", "flat", FLAT, [("p", "q")])
    (root / "connectivity" / "scans.txt").write_text("flat\nhouse\n")
    write_json(root / "r2r" / "R2R_train.json", [episode(1), episode(2, path=("c", "d"), distance=3.0),
                                                   episode(3, scan="flat", path=("q", "p"), distance=2.0)])
    write_json(root / "r2r" / "R2R_test.json", [{"scan": "house", "path_id": 9, "path": ["a"],
                                                  "heading": 1.0, "instructions": ["Go up the stairs."]}])
    fg = episode(1, instructions=["walk to b then c"])
    fg["new_instructions"] = repr([[["walk", "to", "b"], ["then", "c"]]])
    fg["chunk_view"] = [[[1, 2], [2, 3]]]
    write_json(root / "fgr2r" / "FGR2R_val_seen.json", [fg])
    write_json(root / "reverie_bbox" / "house_a.json", {"a": {
        "1": {"name": "sofa", "visible_pos": [0, 35], "bbox2d": [[0, 10, 50, 60], [600, 400, 40, 80]]},
        "2": {"name": "lamp", "visible_pos": [], "bbox2d": []}}})
    write_json(root / "reverie_bbox" / "flat_q.json", {"q": {}})
    (root / "features").mkdir()
    keys = [f"house_{vp}" for vp in HOUSE] + [f"flat_{vp}" for vp in FLAT]
    write_hdf5_features(root / "features" / "resnet.h5",
                        {key: np.full((36, 8), k, dtype=np.float32) for k, key in enumerate(keys)})
    views = root / "views" / "house" / "b"
    views.mkdir(parents=True)
    for ix in range(36):
        (views / f"{ix}.png").write_bytes(b"\x89PNG")
    return root


def corrupt_copy(clean_dir: Path, tmp_path: Path) -> Path:
    root = tmp_path / "data"
    shutil.copytree(clean_dir, root)
    return root


def errors_of(root: Path) -> list[tuple[str, str, str]]:
    report = validate_data_dir(root)
    return [(str(Path(p.file).relative_to(root)), p.record, p.reason) for p in report.errors]


def test_clean_data_dir_passes_with_counts(clean_dir, tmp_path):
    report = validate_data_dir(clean_dir)
    assert report.ok, report.errors
    rows = {g.name: (g.files, g.records, g.errors) for g in report.groups}
    assert rows == {
        "connectivity": (2, 6, 0),
        "r2r/R2R_train.json": (1, 3, 0),
        "r2r/R2R_test.json": (1, 1, 0),
        "fgr2r/FGR2R_val_seen.json": (1, 1, 0),
        "reverie_bbox": (2, 2, 0),
        "features": (1, 6, 0),
        "views": (36, 1, 0),
    }
    assert report.warnings == []
    out = tmp_path / "report.json"
    result = run_cli("validate", "--data-dir", clean_dir, "--json", out)
    assert result.exit_code == 0, result.output
    assert "OK: 0 errors" in result.output and "R2R_train.json" in result.output
    saved = json.loads(out.read_text())
    assert saved["ok"] is True and saved["errors"] == 0 and len(saved["groups"]) == 7


def test_truncated_r2r_json(clean_dir, tmp_path):
    root = corrupt_copy(clean_dir, tmp_path)
    f = root / "r2r" / "R2R_train.json"
    f.write_text(f.read_text()[:120])
    [(file, record, reason)] = errors_of(root)
    assert file == "r2r/R2R_train.json" and record.startswith("line ") and reason.startswith("malformed JSON")


def test_truncated_graph_is_reported_and_its_episodes_are_not_checked(clean_dir, tmp_path):
    root = corrupt_copy(clean_dir, tmp_path)
    f = root / "connectivity" / "house_connectivity.json"
    f.write_text(f.read_text()[:-40])
    [(file, _, reason)] = errors_of(root)
    assert file == "connectivity/house_connectivity.json" and "malformed JSON" in reason
    warnings = [(Path(p.file).name, p.record, p.reason) for p in validate_data_dir(root).warnings]
    assert ("R2R_train.json", "scan house", "2 episodes not checked: the graph of scan house has errors") \
        in warnings
    result = run_cli("validate", "--data-dir", root)
    assert result.exit_code == 1
    assert "connectivity/house_connectivity.json" in result.output and "malformed JSON" in result.output


def test_wrong_viewpoint_id_in_a_path(clean_dir, tmp_path):
    root = corrupt_copy(clean_dir, tmp_path)
    f = root / "r2r" / "R2R_train.json"
    data = json.loads(f.read_text())
    data[0]["path"][1] = "bogus"
    f.write_text(json.dumps(data))
    assert errors_of(root) == [("r2r/R2R_train.json", "path_id 1",
                                "path[1] bogus is not a viewpoint of scan house")]


def test_broken_edge(clean_dir, tmp_path):
    root = corrupt_copy(clean_dir, tmp_path)
    records = connectivity_records(HOUSE, HOUSE_EDGES)
    records[1]["unobstructed"][2] = False  # b -> c
    records[2]["unobstructed"][1] = False  # c -> b
    write_json(root / "connectivity" / "house_connectivity.json", records)
    assert errors_of(root) == [
        ("r2r/R2R_train.json", "path_id 1 step 1", "b -> c is not an edge of scan house"),
        ("fgr2r/FGR2R_val_seen.json", "path_id 1 step 1", "b -> c is not an edge of scan house"),
    ]


def test_one_way_edge(clean_dir, tmp_path):
    root = corrupt_copy(clean_dir, tmp_path)
    records = connectivity_records(HOUSE, HOUSE_EDGES)
    records[3]["unobstructed"][2] = False  # d -> c gone, c -> d kept
    write_json(root / "connectivity" / "house_connectivity.json", records)
    assert errors_of(root) == [("connectivity/house_connectivity.json", "record 2 (c)",
                                "edge c -> d has no reverse edge (unobstructed is not symmetric)")]


def test_pose_of_fifteen_numbers(clean_dir, tmp_path):
    root = corrupt_copy(clean_dir, tmp_path)
    records = connectivity_records(FLAT, [("p", "q")])
    records[1]["pose"] = records[1]["pose"][:15]
    write_json(root / "connectivity" / "flat_connectivity.json", records)
    errors = errors_of(root)
    assert errors[0] == ("connectivity/flat_connectivity.json", "record 1 (q)",
                         "'pose' must be 16 finite numbers (4×4 row-major), got 15 values")


@pytest.mark.parametrize(("change", "record", "reason"), [
    ({"path": []}, "record 0 (path_id 1)", "empty 'path'"),
    ({"instructions": []}, "record 0 (path_id 1)", "empty instruction list"),
    ({"scan": "castle"}, "path_id 1", "unknown scan 'castle' (no connectivity/castle_connectivity.json)"),
])
def test_bad_episode_records(clean_dir, tmp_path, change, record, reason):
    root = corrupt_copy(clean_dir, tmp_path)
    f = root / "r2r" / "R2R_train.json"
    data = json.loads(f.read_text())
    data[0].update(change)
    f.write_text(json.dumps(data))
    assert errors_of(root) == [("r2r/R2R_train.json", record, reason)]


def test_bad_annotations(clean_dir, tmp_path):
    root = corrupt_copy(clean_dir, tmp_path)
    write_json(root / "reverie_bbox" / "house_a.json", {"a": {
        "1": {"name": "sofa", "visible_pos": [0, 36], "bbox2d": [[0, 10, 50, 60], [1, 2, 3, 4]]},
        "2": {"name": "lamp", "visible_pos": [3], "bbox2d": []},
        "3": {"name": "bed", "visible_pos": [3], "bbox2d": [[1, 2, -3, 4]]}}})
    write_json(root / "reverie_bbox" / "house_zz.json", {"zz": {}})
    write_json(root / "reverie_bbox" / "flat_p.json", {"q": {}})
    (root / "reverie_bbox" / "house_b.json").write_text('{"b": {"1": {"name"')
    errors = errors_of(root)
    assert ("reverie_bbox/house_a.json", "object 1",
            "visible_pos holds 36: view indices are integers 0-35") in errors
    assert ("reverie_bbox/house_a.json", "object 2",
            "1 visible views but 0 boxes in bbox2d (one per view)") in errors
    assert ("reverie_bbox/house_a.json", "object 3 bbox2d[0]",
            "[1, 2, -3, 4] is not [x, y, w, h] with w, h >= 0") in errors
    assert ("reverie_bbox/house_zz.json", "", "viewpoint zz is not in the graph of scan house") in errors
    assert ("reverie_bbox/flat_p.json", "",
            "expected an object with the single key 'p' (the viewpoint), got ['q']") in errors
    assert any(e[0] == "reverie_bbox/house_b.json" and "malformed JSON" in e[2] for e in errors)
    assert len(errors) == 6


def test_incomplete_view_folder(clean_dir, tmp_path):
    root = corrupt_copy(clean_dir, tmp_path)
    (root / "views" / "house" / "b" / "7.png").unlink()
    (root / "views" / "castle" / "x").mkdir(parents=True)
    (root / "views" / "castle" / "x" / "0.jpg").write_bytes(b"")
    errors = errors_of(root)
    assert ("views", "house/b", "1 of 36 view images missing (first: 7)") in errors
    assert ("views", "castle/x", "unknown scan 'castle' (no connectivity file)") in errors


def test_feature_keys_must_be_known_viewpoints(clean_dir, tmp_path):
    root = corrupt_copy(clean_dir, tmp_path)
    write_hdf5_features(root / "features" / "resnet.h5", {
        "house_a": np.zeros((36, 8), np.float32), "castle_x": np.zeros((36, 8), np.float32)})
    (root / "features" / "clip.tsv").write_text("not\ta feature file\n")
    report = validate_data_dir(root)
    errors = [(Path(p.file).name, p.record, p.reason) for p in report.errors]
    assert ("resnet.h5", "castle_x", "1 keys are not '<scan>_<viewpoint>' of a known viewpoint") in errors
    assert any(name == "clip.tsv" for name, _, _ in errors)
    assert [p.reason for p in report.warnings if p.file.endswith("resnet.h5")] == [
        "3 included viewpoints of its 2 scans have no features"]


def test_listed_scan_without_graph(clean_dir, tmp_path):
    root = corrupt_copy(clean_dir, tmp_path)
    (root / "connectivity" / "scans.txt").write_text("flat\nhouse\nattic\n")
    assert errors_of(root) == [("connectivity/scans.txt", "line 3",
                                "scan attic is listed but has no connectivity file")]


def test_not_a_data_dir(tmp_path):
    result = run_cli("validate", "--data-dir", tmp_path)
    assert result.exit_code == 1
    assert "no connectivity/ folder" in result.output


def test_sample_world_is_valid():
    sample = pytest.importorskip("syfis.sample")
    if not hasattr(sample, "default_sample_world"):
        pytest.skip("the sample world has not landed yet")
    report = validate_data_dir(sample.default_sample_world().root)
    assert report.ok, [str(p) for p in report.errors[:5]]


@pytest.mark.shared_data
def test_real_data_has_no_errors(shared_data):
    report = validate_data_dir(shared_data)
    assert report.errors == []
    rows = {g.name: g for g in report.groups}
    assert rows["connectivity"].files == 90 and rows["connectivity"].records == 10800
    splits = ("train", "val_seen", "val_unseen", "test")
    assert {name: rows[f"r2r/R2R_{name}.json"].records for name in splits} \
        == {"train": 4675, "val_seen": 340, "val_unseen": 783, "test": 1391}
    assert rows["reverie_bbox"].files == 10567 and rows["reverie_bbox"].records == 38293
    assert rows["fgr2r/FGR2R_val_seen.json"].warnings == 1  # path_id 757: 4 instructions, 3 sub-lists


def test_without_data_dir_the_sample_world_is_validated():
    result = run_cli("validate")
    assert result.exit_code == 0, result.output
    assert "sample world" in result.output and "OK: 0 errors" in result.output


def test_bad_data_dir_is_one_line_without_traceback(tmp_path):
    # A real process, not CliRunner: the entry point must turn the error into one line and exit 1.
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "syfis.cli.app", "validate", "--data-dir", str(tmp_path / "nope")],
        capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr
    assert "not a syfis data dir" in proc.stderr
