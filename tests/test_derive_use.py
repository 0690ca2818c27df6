"""R4R and R2R-Last in use: agent training and evaluation on the sample world's files, SyFiS builds."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import torch
from conftest import run_cli

from syfis.agent.checkpoint import load_checkpoint
from syfis.agent.config import load_config

torch.set_num_threads(1)

TINY = dict(hidden=32, heads=4, intermediate=64, la_layers=1, vl_layers=1, max_positions=128,
            batch_size=2, lr=1e-3, log_every=1, eval_every=2, checkpoint_every=2, iters=2, rl_weight=0.0,
            eval_max_episodes=6)


def test_dataset_defaults():
    assert load_config("small").max_actions == 15
    r4r = load_config("small", dataset="r4r")
    assert (r4r.dataset, r4r.max_actions, r4r.max_instr_len) == ("r4r", 30, 100)
    assert load_config("small", dataset="r4r", max_actions=40).max_actions == 40  # an override still wins
    last = load_config("small", dataset="r2r-last")
    assert last.ss_weight == 0.0 and last.sig_weight == load_config("small").sig_weight
    with pytest.raises(Exception, match="unknown dataset"):
        load_config("small", dataset="r3r")


@pytest.mark.slow
@pytest.mark.parametrize("dataset", ["r4r", "r2r-last"])
def test_train_and_eval_on_derived_files(sample_world_full, tmp_path, dataset):
    data = sample_world_full
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text("".join(f"{k}: {v}\n" for k, v in TINY.items()))
    out = tmp_path / "run"
    result = run_cli("train-agent", "--data-dir", data.root, "--dataset", dataset, "--config", cfg,
                     "--out", out)
    assert result.exit_code == 0, result.output
    ckpt = load_checkpoint(out / "latest.pt")
    assert ckpt["config"]["dataset"] == dataset
    train_file = data.episodes_file(dataset, "train")
    n_instr = sum(len(r["instructions"]) for r in json.loads(train_file.read_text()))
    assert f"{n_instr} training instructions" in result.output
    metrics_file = tmp_path / "m.json"
    preds = tmp_path / "p.json"
    result = run_cli("eval-agent", out / "latest.pt", "--data-dir", data.root, "--split", "val_unseen",
                     "--out", preds, "--metrics-out", metrics_file)
    assert result.exit_code == 0, result.output
    assert all(name in result.output for name in ("SR", "SPL", "nDTW", "sDTW", "CLS"))
    metrics = json.loads(metrics_file.read_text())
    episodes = json.loads(data.episodes_file(dataset, "val_unseen").read_text())
    ids = {f"{r['path_id']}_{j}" for r in episodes for j in range(len(r["instructions"]))}
    predicted = json.loads(preds.read_text())
    assert {p["instr_id"] for p in predicted} == ids and metrics["episodes"] == len(ids)
    budget = 30 if dataset == "r4r" else 15
    assert ckpt["config"]["max_actions"] == budget
    assert max(len(p["trajectory"]) for p in predicted) <= budget + 1
    if dataset == "r2r-last":
        assert ckpt["config"]["ss_weight"] == 0.0
        # R2R-Last keeps R2R's paths: the goals are R2R's
        r2r = json.loads(data.r2r_file("val_unseen").read_text())
        assert [r["path"] for r in episodes] == [r["path"] for r in r2r]
    # the same file given explicitly scores the same predictions the same way
    result = run_cli("eval-agent", "--predictions", preds, "--data-dir", data.root,
                     "--episodes", data.episodes_file(dataset, "val_unseen"),
                     "--metrics-out", tmp_path / "m2.json")
    assert result.exit_code == 0, result.output
    assert json.loads((tmp_path / "m2.json").read_text()) == metrics


def test_r4r_episodes_carry_fg_chunks(sample_world_full):
    from syfis.features.stores import open_features
    from syfis.navigation.episodes import load_nav_episodes

    data = sample_world_full
    graphs = data.graphs()
    store = open_features(next(data.features_dir.glob("*.h5")))
    fg = data.fg_beside(data.r4r_file("train"))
    assert fg == data.fgr4r_file("train")
    assert data.fg_beside(Path(os.path.relpath(data.r4r_file("train")))) == fg  # however it is spelled
    assert data.fg_beside(data.r2r_last_file("train")) is None  # one sentence: no sub-instructions
    episodes, _ = load_nav_episodes(data.r4r_file("train"), graphs, store, fg)
    with_chunks = [ep for ep in episodes if ep.chunks]
    assert with_chunks
    for ep in with_chunks:  # chunks cover the joined path end to end, neighbours sharing a viewpoint
        assert ep.chunks[0][0] == 0 and ep.chunks[-1][1] == len(ep.path) - 1
        assert all(a[1] == b[0] for a, b in zip(ep.chunks, ep.chunks[1:], strict=False))


def test_build_and_inspect_r4r_paths_with_repeated_viewpoints(sample_world, tmp_path):
    r4r = sample_world.r4r_file("val_seen")
    records = json.loads(r4r.read_text())
    assert any(len(set(r["path"])) < len(r["path"]) for r in records)  # R4R paths revisit viewpoints
    out = tmp_path / "build"
    result = run_cli("build", "--split", "val_seen", "--data-dir", sample_world.root, "--trajectories", r4r,
                     "--out", out)
    assert result.exit_code == 0, result.output
    rows = pq.read_table(sorted((out / "data").glob("val_seen-*.parquet"))).to_pylist()
    by_path = {str(r["path_id"]): r["path"] for r in records}
    seen = set()
    for row in rows:
        path = by_path[row["path_id"]]
        k = row["step"]
        assert row["num_steps"] == len(path) and (row["path_id"], k) not in seen
        seen.add((row["path_id"], k))
        assert row["viewpoint"] == path[k]
        assert row["next_viewpoint"] == (path[k + 1] if k + 1 < len(path) else None)  # None: STOP
    result = run_cli("inspect", out, "--validate")
    assert result.exit_code == 0, result.output
    assert "valid" in result.output and f"{len(rows)}" in result.output
