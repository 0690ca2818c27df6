"""Output of `syfis build` on the sample world: schema, info.json, splits in `datasets`, determinism
across workers / shards / PYTHONHASHSEED, and resuming after the process is killed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from conftest import REPO, run_cli

from syfis.builder.columns import SCHEMA_WITH_TIER
from syfis.io.hashing import sha256_file


def read_rows(out: Path, split: str) -> pa.Table:
    files = sorted((out / "data").glob(f"{split}-*.parquet"))
    return pa.concat_tables([pq.read_table(f) for f in files]).replace_schema_metadata(None)


@pytest.fixture(scope="module")
def sample_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("sample") / "out"
    for split in ("train", "val_seen", "val_unseen"):
        result = run_cli("build", "--split", split, "--out", out)
        assert result.exit_code == 0, result.output
    assert "sample world" in " ".join(result.output.split())
    return out


def test_schema_and_row_invariants(sample_out):
    table = read_rows(sample_out, "train")
    assert table.schema.equals(SCHEMA_WITH_TIER)  # the default rule's rows say their tier
    rows = table.to_pylist()
    assert rows
    keys = [(int(r["traj_id"]), r["step"]) for r in rows]
    assert keys == sorted(keys) and len(set(keys)) == len(keys)
    for r in rows:
        assert r["split"] == "train" and r["traj_id"] == r["path_id"]
        assert 0 <= r["agent_view"] < 36 and 0 <= r["target_view"] < 36
        assert (r["next_viewpoint"] is None) == (r["category"] == "STOP") == (r["step"] == r["num_steps"] - 1)
        said = "" if r["tier"] == "motion_only" else f" the {r['landmark']}"  # docs/build.md "Landmark tiers"
        assert r["positive"] == f"{r['verb']}{said}" and r["anchor"].endswith(said)
        assert r["anchor"] != r["positive"]
        if r["tier"] == "target":
            assert r["landmark"] in r["distinctive"] and not r["fallback"]
        if r["tier"] == "target_nondistinctive":
            assert r["landmark"] in r["hard"] and r["fallback"]
        texts = [n["text"] for n in r["negatives"]]
        assert len(texts) == r["num_negatives"] <= 3 and r["positive"] not in texts
        for n in r["negatives"]:
            rooms = r["tier"].startswith("room")  # a room's easy negatives include the other rooms
            assert n["landmark"] in (r["hard"] if n["kind"] == "hard" else r["easy"]) or rooms
            assert n["landmark"] != r["landmark"]
        assert len(r["candidates"]) == len(r["candidate_views"])
        assert len(r["target_scores"]) == len(r["target_labels"])
        assert set(r["distinctive"]) | set(r["hard"]) == set(r["target_labels"])


def test_info_json_and_card(sample_out):
    info = json.loads((sample_out / "meta" / "info.json").read_text())
    assert set(info["splits"]) == {"train", "val_seen", "val_unseen"}
    assert info["schema_version"] == "syfis.dataset/1" and "pyarrow" in info["packages"]
    train = info["splits"]["train"]
    assert train["complete"] and train["config"]["seed"] == 0 and train["config"]["negatives"] == 3
    assert train["detector_id"]["detector"] == "annotations"
    assert train["inputs"]["trajectories"]["sha256"] and train["inputs"]["sample_world"] is True
    assert sum(train["categories"].values()) == train["rows"] == info["rows"]["train"]
    assert train["rows"] + sum(train["dropped_steps"].values()) == train["steps"]
    assert sum(s["rows"] for s in train["shards"]) == train["rows"]
    for shard in train["shards"]:
        assert sha256_file(sample_out / "data" / shard["file"]) == shard["sha256"]
    assert [s["name"] for s in train["pipeline"]][:2] == ["read_trajectories", "resolve_against_graphs"]
    card = (sample_out / "README.md").read_text()
    assert "- split: val_seen\n    path: data/val_seen-*.parquet" in card
    assert "- split: val_unseen\n    path: data/val_unseen-*.parquet" in card


def test_datasets_loads_each_split_by_name(sample_out, tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_DATASETS_CACHE", str(tmp_path / "hf"))
    import datasets

    info = json.loads((sample_out / "meta" / "info.json").read_text())
    for loaded in (
        datasets.load_dataset("parquet", data_dir=str(sample_out)),
        datasets.load_dataset(str(sample_out)),
    ):
        assert {k: len(v) for k, v in loaded.items()} == {s: e["rows"] for s, e in info["splits"].items()}
        assert set(loaded["val_unseen"]["split"]) == {"val_unseen"}


def test_workers_shards_and_hash_seed_give_identical_rows(sample_out, tmp_path):
    table = sample_out / "landmarks" / "annotations.parquet"
    reference = read_rows(sample_out, "train")
    result = run_cli(
        "build",
        "--split",
        "train",
        "--out",
        tmp_path / "a",
        "--landmark-table",
        table,
        "--workers",
        "2",
        "--num-shards",
        "3",
    )
    assert result.exit_code == 0, result.output
    assert len(list((tmp_path / "a" / "data").glob("train-*-of-00003.parquet"))) == 3
    assert read_rows(tmp_path / "a", "train").equals(reference)
    env = {**os.environ, "PYTHONHASHSEED": "977"}
    subprocess.run(
        [
            sys.executable,
            "-m",
            "syfis.cli.app",
            "build",
            "--split",
            "train",
            "--out",
            str(tmp_path / "b"),
            "--landmark-table",
            str(table),
            "--num-shards",
            "2",
        ],
        cwd=REPO,
        env=env,
        check=True,
        capture_output=True,
    )
    assert read_rows(tmp_path / "b", "train").equals(reference)
    other_seed = run_cli(
        "build", "--split", "train", "--out", tmp_path / "c", "--landmark-table", table, "--seed", "1"
    )
    assert other_seed.exit_code == 0
    assert read_rows(tmp_path / "c", "train").column("positive") != reference.column("positive")


def test_rerun_skips_and_foreign_shards_need_overwrite(sample_out):
    shard = sample_out / "data" / "val_seen-00000-of-00001.parquet"
    before = shard.stat().st_mtime_ns
    again = run_cli("build", "--split", "val_seen", "--out", sample_out)
    assert again.exit_code == 0 and "resuming: 1 of 1" in again.output
    assert shard.stat().st_mtime_ns == before
    changed = run_cli("build", "--split", "val_seen", "--out", sample_out, "--negatives", "2")
    assert changed.exit_code == 1 and "--overwrite" in changed.output
    assert shard.stat().st_mtime_ns == before


def test_killed_build_resumes_to_the_same_rows(sample_out, tmp_path):
    paths = tmp_path / "aug.json"
    assert run_cli("paths", "--num", "12000", "--out", paths).exit_code == 0
    records = json.loads(paths.read_text())
    assert len(records) == 12000 and all(5 <= len(r["path"]) <= 8 for r in records)
    table = sample_out / "landmarks" / "annotations.parquet"
    args = [
        "build",
        "--split",
        "aug",
        "--trajectories",
        str(paths),
        "--landmark-table",
        str(table),
        "--num-shards",
        "24",
    ]
    assert run_cli(*args, "--out", tmp_path / "whole").exit_code == 0
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "syfis.cli.app", *args, "--out", str(out)],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None and not list((out / "data").glob("aug-*.parquet")):
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = list((out / "data").glob("aug-*.parquet"))
    assert 0 < len(finished) < 24, "the build was not interrupted mid-way"
    assert not (out / "meta" / "info.json").exists()
    resumed = run_cli(*args, "--out", out)
    assert resumed.exit_code == 0 and f"resuming: {len(finished)} of 24" in resumed.output
    assert read_rows(out, "aug").equals(read_rows(tmp_path / "whole", "aug"))
    assert not list((out / "data").glob(".*.tmp"))
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["splits"]["aug"]["complete"] and len(info["splits"]["aug"]["shards"]) == 24


def test_card_licence_follows_the_data():
    from syfis.builder.output import dataset_card
    from syfis.dataset import DatasetInfo

    sample = DatasetInfo.from_dict({"splits": {"train": {"inputs": {"sample_world": True}}}}, "x")
    real = DatasetInfo.from_dict({"splits": {"train": {"inputs": {"sample_world": True}},
                                             "val_seen": {"inputs": {"sample_world": False}}}}, "x")
    card = dataset_card(sample)
    assert "license: mit" in card and "matterport3d" not in card.split("---")[1]
    assert "license_name: matterport3d-academic" in dataset_card(real)
