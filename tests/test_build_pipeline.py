"""`syfis build` end to end on a hand-made world whose every row is computed by hand."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from conftest import run_cli

from syfis.landmarks.table import LandmarkTable

# scanX: A at the origin; B north, C east, D south, E north-ish (same view as B), F north of B.
POSITIONS = {"A": (0, 0), "B": (0, 2), "C": (2, 0), "D": (0, -2), "E": (0.2, 3), "F": (0, 4)}
EDGES = [("A", "B"), ("A", "C"), ("A", "D"), ("A", "E"), ("B", "F")]
# Views (scan, viewpoint, ix) -> labels; views 12 = north, 15 = east, 18 = south, 21 = west (level row).
LABELS = {
    ("A", 12): ("sofa", "lamp"),
    ("A", 15): ("lamp", "tv"),
    ("A", 18): ("sink",),
    ("B", 12): ("door",),
    ("B", 18): ("sofa",),
    ("F", 12): ("window", "plant"),
    ("F", 18): ("plant",),
}


def _vp(name: str) -> str:
    return name * 32  # looks like a Matterport3D viewpoint id


def write_world(root: Path) -> Path:
    names = list(POSITIONS)
    conn = root / "connectivity"
    conn.mkdir(parents=True)
    records = []
    for a in names:
        x, y = POSITIONS[a]
        linked = {b for e in EDGES for b in e if a in e and b != a}
        records.append(
            {
                "image_id": _vp(a),
                "pose": [1, 0, 0, x, 0, 1, 0, y, 0, 0, 1, 1.5, 0, 0, 0, 1],
                "included": True,
                "visible": [b in linked for b in names],
                "unobstructed": [b in linked for b in names],
                "height": 1.5,
            }
        )
    (conn / "scanX_connectivity.json").write_text(json.dumps(records))
    (conn / "scans.txt").write_text("scanX\n")
    r2r = root / "r2r"
    r2r.mkdir()
    eps = [
        {
            "scan": "scanX",
            "path_id": 7,
            "path": [_vp(v) for v in "ABF"],
            "heading": 0.0,
            "instructions": ["Walk past the sofa to the window."],
            "distance": 4.0,
        },
        {
            "scan": "scanX",
            "path_id": 3,
            "path": [_vp(v) for v in "CAD"],
            "heading": 1.5707963,
            "instructions": ["Go to the sink."],
            "distance": 4.0,
        },
        {"scan": "nope", "path_id": 100, "path": [_vp("A"), _vp("B")], "heading": 0.0, "instructions": ["x"]},
        {
            "scan": "scanX",
            "path_id": 101,
            "path": [_vp("A"), "Z" * 32],
            "heading": 0.0,
            "instructions": ["x"],
        },
        {"scan": "scanX", "path_id": 102, "path": [_vp("A")], "heading": 0.0, "instructions": ["x"]},
        {
            "scan": "scanX",
            "path_id": 103,
            "path": [_vp("C"), _vp("D")],
            "heading": 0.0,
            "instructions": ["x"],
        },
        {"scan": "scanX", "path_id": 7, "path": [_vp("A"), _vp("C")], "heading": 0.0, "instructions": ["x"]},
    ]
    (r2r / "R2R_train.json").write_text(json.dumps(eps))
    table = LandmarkTable({"detector": "hand-made"})
    for (vp, ix), labels in LABELS.items():
        table.add(("scanX", _vp(vp), ix), labels, [1.0 / (k + 1) for k in range(len(labels))])
    pq.write_table(table.to_arrow(), root / "table.parquet")
    return root


@pytest.fixture(scope="module")
def hand_build(tmp_path_factory):
    root = write_world(tmp_path_factory.mktemp("handworld"))
    out = root / "out"
    result = run_cli(
        "build",
        "--split",
        "train",
        "--data-dir",
        root,
        "--landmark-table",
        root / "table.parquet",
        "--out",
        out,
        "--landmark-rule",  # these rows are the paper's rule, worked out by hand
        "paper",
    )
    assert result.exit_code == 0, result.output
    rows = pq.read_table(out / "data" / "train-00000-of-00001.parquet").to_pylist()
    info = json.loads((out / "meta" / "info.json").read_text())
    return rows, info, result.output


def test_hand_made_rows(hand_build):
    rows, _, _ = hand_build
    got = {(r["traj_id"], r["step"]): r for r in rows}
    assert list(got) == [("3", 1), ("7", 0), ("7", 1), ("7", 2)]  # sorted by id, then step
    a, b, stop, left = got["7", 0], got["7", 1], got["7", 2], got["3", 1]
    # Step A -> B: E shares B's view 12, so O = labels(15) ∪ labels(18).
    assert (a["agent_view"], a["target_view"], a["category"]) == (12, 12, "FORWARD")
    assert (a["distinctive"], a["hard"], a["easy"]) == (["sofa"], ["lamp"], ["sink", "tv"])
    assert a["landmark"] == "sofa" and a["positive"] == f"{a['verb']} the sofa" and not a["fallback"]
    assert a["anchor"].endswith(" the sofa") and a["anchor"] != a["positive"]
    assert sorted((n["landmark"], n["kind"]) for n in a["negatives"]) == [
        ("lamp", "hard"),
        ("sink", "easy"),
        ("tv", "easy"),
    ]
    assert a["num_negatives"] == 3
    assert a["candidates"] == [_vp(v) for v in "BCDE"] and a["candidate_views"] == [12, 15, 18, 12]
    assert a["next_viewpoint"] == _vp("B") and a["rel_heading_deg"] == pytest.approx(0.0, abs=1e-4)
    assert a["instructions"] == ["Walk past the sofa to the window."] and a["num_steps"] == 3
    assert (b["distinctive"], b["easy"], b["num_negatives"]) == (["door"], ["sofa"], 1)
    # STOP at F looking north (view 12): T = labels(12); its only candidate B is in view 18.
    assert (stop["category"], stop["target_view"], stop["next_viewpoint"]) == ("STOP", 12, None)
    assert stop["rel_heading_deg"] is None and stop["elevation_deg"] is None
    assert (stop["distinctive"], stop["hard"], stop["landmark"]) == (["window"], ["plant"], "window")
    assert [(n["landmark"], n["kind"]) for n in stop["negatives"]] == [("plant", "hard")]
    # Path 3 enters A from C looking west (view 21); A -> D is 90° to the left.
    assert (left["agent_view"], left["target_view"], left["category"]) == (21, 18, "LEFT")
    assert left["rel_heading_deg"] == pytest.approx(-90.0, abs=1e-3)
    assert left["distinctive"] == ["sink"] and left["easy"] == ["lamp", "sofa", "tv"]


def test_hand_made_skips_are_counted_and_reported(hand_build):
    _, info, output = hand_build
    split = info["splits"]["train"]
    assert split["dropped_trajectories"] == {
        "duplicate_traj_id": 1,
        "path_of_length_1": 1,
        "target_not_among_candidates": 1,
        "unknown_scan": 1,
        "unknown_viewpoint": 1,
    }
    # C's view 21 and D's view 18 are not in the table: those two steps are skipped, by name.
    assert split["dropped_steps"] == {"target_view_not_detected": 2}
    assert split["steps"] == 6 and split["rows"] == 4
    assert "unknown_scan" in output and "target_view_not_detected" in output


def test_malformed_trajectory_file_is_one_clear_error(tmp_path):
    root = write_world(tmp_path / "w")
    bad = tmp_path / "bad.json"
    bad.write_text('[{"scan": "scanX", "path_id": 1, "path": "AB", "heading": 0}]')
    result = run_cli(
        "build",
        "--split",
        "x",
        "--data-dir",
        root,
        "--trajectories",
        bad,
        "--landmark-table",
        root / "table.parquet",
        "--out",
        tmp_path / "o",
    )
    assert result.exit_code == 1
    text = " ".join(result.output.split())
    assert "bad.json [record 0 (path_id 1)]" in text and "'path' must be" in text
    truncated = tmp_path / "cut.json"
    truncated.write_text((root / "r2r" / "R2R_train.json").read_text()[:150])
    result = run_cli(
        "build",
        "--split",
        "x",
        "--data-dir",
        root,
        "--trajectories",
        truncated,
        "--landmark-table",
        root / "table.parquet",
        "--out",
        tmp_path / "o",
    )
    text = " ".join(result.output.split())
    assert result.exit_code == 1 and "cut.json" in text and "malformed JSON" in text


def test_bad_options_are_errors(tmp_path):
    root = write_world(tmp_path / "w")
    common = [
        "build",
        "--data-dir",
        root,
        "--landmark-table",
        root / "table.parquet",
        "--out",
        tmp_path / "o",
    ]
    for extra, message in (
        (["--split", "train", "--hard-negatives", "5"], "--hard-negatives"),
        (["--split", "train", "--template", "{verb}"], "{landmark}"),
        (["--split", "val"], "no R2R file for split 'val'"),
    ):
        result = run_cli(*common, *extra)
        assert result.exit_code == 1 and message in " ".join(result.output.split())


def _flat(chunks) -> dict:
    """The fields of a file's chunks, concatenated (viewpoints as names: interning is per chunk)."""
    out: dict = {"traj_id": [], "scan": [], "instructions": [], "heading": [], "lengths": [], "path": []}
    for c in chunks:
        for name in ("traj_id", "scan", "instructions"):
            values = getattr(c, name)  # lists, or Arrow arrays from the line reader
            out[name] += values if isinstance(values, list) else values.to_pylist()
        out["heading"] += c.heading.tolist()
        out["lengths"] += c.lengths().tolist()
        out["path"] += [c.names[i] for i in c.path]
    return out


def test_line_reader_and_record_reader_agree(tmp_path, monkeypatch):
    from syfis.builder import trajectories
    from syfis.builder.augment import write_r2r
    from syfis.builder.trajectories import LayoutChanged, read_chunks

    root = write_world(tmp_path / "w")
    records = json.loads((root / "r2r" / "R2R_train.json").read_text())
    records.append({"scan": "scanX", "path_id": 8, "path": [_vp("A")], "heading": -1.0})  # no instructions
    write_r2r(records, tmp_path / "lines.json")
    (tmp_path / "indented.json").write_text(json.dumps(records, indent=2))
    (tmp_path / "one_line.json").write_text(json.dumps(records))
    assert trajectories._line_blocks(tmp_path / "one_line.json") is None  # not one record per line
    slow = _flat(read_chunks(tmp_path / "one_line.json", records=3))
    assert len(slow["traj_id"]) == 8 and slow["instructions"][-1] == []
    for file in ("lines.json", "indented.json"):
        assert _flat(read_chunks(tmp_path / file)) == slow
        assert _flat(read_chunks(tmp_path / file, fast=False)) == slow
    # Blocks of a few lines (cut where a short probe past each block's end finds a newline, or further
    # on for lines longer than the probe), parsed side by side: the same records in the same order.
    with monkeypatch.context() as m:
        m.setattr(trajectories, "_FAST_BLOCK", 300)
        m.setattr(trajectories, "_CUT_PROBE", 16)
        blocks = list(trajectories._line_blocks(tmp_path / "lines.json"))
        assert len(blocks) >= 3 and all(b.endswith(b"\n") for b in blocks[:-1])
        assert b"".join(blocks) == (tmp_path / "lines.json").read_bytes().strip()[1:-1]
        for threads in (1, 2, 3):
            assert _flat(read_chunks(tmp_path / "lines.json", threads=threads)) == slow
    # Windows line ends: the record commas before "\r\n" are blanked too, and the line reader takes it.
    (tmp_path / "crlf.json").write_bytes((tmp_path / "lines.json").read_bytes().replace(b"\n", b"\r\n"))
    assert trajectories._line_blocks(tmp_path / "crlf.json") is not None
    assert _flat(trajectories._line_chunks(trajectories._line_blocks(tmp_path / "crlf.json"))) == slow
    # A record the fast reader cannot take (a number in the path) goes to the precise reader.
    records[0]["path"][1] = 5
    write_r2r(records, tmp_path / "bad.json")
    from syfis.errors import DataError

    with pytest.raises(DataError, match=r"record 0 \(path_id 7\)"):
        list(read_chunks(tmp_path / "bad.json"))
    # ... also when the line reader met it only after handing out chunks (small blocks here).
    records[0]["path"][1], records[6]["path"][1] = _vp("B"), 5
    write_r2r(records, tmp_path / "late.json")
    monkeypatch.setattr(trajectories, "_FAST_BLOCK", 300)
    for threads in (1, 2):
        with pytest.raises(LayoutChanged):
            list(read_chunks(tmp_path / "late.json", threads=threads))
    result = run_cli("build", "--split", "late", "--data-dir", root, "--trajectories", tmp_path / "late.json",
                     "--landmark-table", root / "table.parquet", "--out", tmp_path / "o")
    assert result.exit_code == 1 and "record 6 (path_id 7)" in " ".join(result.output.split())


def test_sampled_paths_are_shortest_paths_on_train_scans():
    from syfis.builder.augment import sample_paths, train_scans
    from syfis.sample import default_sample_world

    data = default_sample_world()
    store = data.graphs()
    scans = train_scans(data)
    records = list(sample_paths(store, scans, 300, seed=5))
    assert records == list(sample_paths(store, scans, 300, seed=5))
    assert records != list(sample_paths(store, scans, 300, seed=6))
    for rec in records:
        assert rec["scan"] in scans and 4 <= len(rec["path"]) - 1 <= 7
        graph = store[rec["scan"]]
        assert rec["path"] == graph.shortest_path(rec["path"][0], rec["path"][-1])
        assert rec["distance"] == pytest.approx(graph.path_length(rec["path"]), abs=1e-3)
        assert 0 <= rec["heading"] < 6.2832 and rec["instructions"] == []


def test_config_file_cli_overrides_and_phrase_book(tmp_path):
    root = write_world(tmp_path / "w")
    phrases = tmp_path / "verbs.json"
    phrases.write_text(json.dumps({"categories": {
        "FORWARD": [{"phrase": "walk past", "verb": "walk"}, {"phrase": "go into", "verb": "go"}],
        "STOP": ["stop at", "wait by"]}}))  # no LEFT phrase at all
    config = tmp_path / "build.yaml"
    config.write_text(f"seed: 3\nnegatives: 2\nhard-negatives: 0\ntemplate: '{{verb}} the {{landmark}}'\n"
                      f"phrases: {phrases}\nlandmark_table: {root / 'table.parquet'}\n")
    out = tmp_path / "o"
    result = run_cli("build", "--split", "train", "--data-dir", root, "--config", config, "--seed", "4",
                     "--out", out, "--landmark-rule", "paper")
    assert result.exit_code == 0, result.output
    entry = json.loads((out / "meta" / "info.json").read_text())["splits"]["train"]
    cfg = entry["config"]
    assert (cfg["seed"], cfg["negatives"], cfg["hard_negatives"]) == (4, 2, 0)
    # The LEFT move of path 3 has no phrase to describe it: a named skip, not a crash.
    assert entry["dropped_steps"]["category_has_no_phrases"] == 1
    rows = pq.read_table(out / "data" / "train-00000-of-00001.parquet").to_pylist()
    first = next(r for r in rows if (r["traj_id"], r["step"]) == ("7", 0))
    assert first["positive"] == f"{first['verb']} the sofa" and first["verb"] in ("walk past", "go into")
    assert {first["verb"], first["anchor"].removesuffix(" the sofa")} == {"walk past", "go into"}
    assert [n["kind"] for n in first["negatives"]] == ["easy", "easy"]
    bad = tmp_path / "bad.yaml"
    bad.write_text("negatvies: 2\n")
    result = run_cli("build", "--split", "train", "--data-dir", root, "--config", bad, "--out", out)
    assert result.exit_code == 1 and "unknown build option" in result.output
