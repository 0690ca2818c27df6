"""TensorBoard event files from both training loops, wandb when asked (issue 20 item 12)."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import types

import pytest
import torch
from conftest import REPO
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from test_env import tiny_world
from test_translator_toy import make_toy_dataset

from syfis.agent.config import AgentConfig
from syfis.agent.train import TrainSetup
from syfis.agent.train import train as train_agent
from syfis.runtime.tracking import WANDB_ID_FILE, Tracker
from syfis.translator.config import load_config
from syfis.translator.train import train as train_translator

torch.set_num_threads(1)

AGENT_TINY = dict(hidden=32, heads=4, intermediate=64, la_layers=1, vl_layers=1, max_positions=64,
                  batch_size=2, lr=1e-3, log_every=1, eval_every=2, checkpoint_every=2, iters=4,
                  use_translator=False, rl_weight=0.0)
TRANSLATOR_TINY = {"hidden": 16, "embed": 8, "steps": 4, "batch_size": 4, "eval_every": 2,
                   "checkpoint_every": 0, "log_every": 2, "eval_max_examples": 16}


def events(run) -> dict[str, list[tuple[int, float]]]:
    acc = EventAccumulator(str(run))
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def test_tracker_writes_finite_numbers_and_a_rate(tmp_path, monkeypatch):
    clock = iter([10.0, 12.0, 13.0])  # start, first log, second log
    monkeypatch.setattr("syfis.runtime.tracking.time.perf_counter", lambda: next(clock))
    with Tracker(tmp_path) as tracker:
        tracker.log("train", 4, {"loss": 2.5, "note": "text", "nan": float("nan"), "flag": True},
                    rate="steps")
        tracker.log("train", 10, {"loss": 1.5}, rate="steps")
    got = events(tmp_path)
    assert got == {"train/loss": [(4, 2.5), (10, 1.5)],
                   "train/steps_per_s": [(4, 2.0), (10, 6.0)]}  # 4 steps in 2 s, then 6 in 1 s


def test_agent_run_logs_losses_lr_rate_and_metrics(tmp_path):
    data = tiny_world(tmp_path / "world")
    run = tmp_path / "agent"
    train_agent(AgentConfig(**AGENT_TINY), TrainSetup(data.root, run), progress=False)
    got = events(run)
    log = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    losses = [(r["train"]["iter"], r["train"]["loss"]) for r in log if "train" in r]
    assert [(s, pytest.approx(v)) for s, v in got["train/loss"]] == losses  # the same numbers as log.jsonl
    assert [v for _, v in got["train/lr"]] == pytest.approx([1e-3] * 4)
    assert [s for s, _ in got["train/iterations_per_s"]] == [1, 2, 3, 4]
    evals = [r["eval"] for r in log if "eval" in r]
    for name in ("SR", "SPL", "nDTW", "NE"):
        assert got[f"eval/val_unseen/{name}"] == [(e["iter"], pytest.approx(e[name])) for e in evals]


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    return make_toy_dataset(tmp_path_factory.mktemp("toy"))


def test_translator_run_logs_losses_lr_rate_and_metrics(toy, tmp_path):
    data, feats = toy
    run = tmp_path / "translator"
    train_translator(data, feats, run, config=load_config("small", **TRANSLATOR_TINY),
                     val_splits=("val_unseen",), curve=False, device="cpu")
    got = events(run)
    log = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    train_log = [r for r in log if "loss" in r]
    for name in ("loss", "sig", "dsl", "lr"):
        assert got[f"train/{name}"] == [(r["step"], pytest.approx(r[name])) for r in train_log]
    assert [s for s, _ in got["train/steps_per_s"]] == [2, 4]
    assert "train/step" not in got  # the x axis, not a scalar
    evals = [r for r in log if r.get("eval") == "val_unseen"]
    assert [s for s, _ in got["eval/val_unseen/sig_token_accuracy"]] == [r["step"] for r in evals] == [2, 4]


def test_wandb_gets_the_same_scalars_and_resumes_its_run(toy, tmp_path, monkeypatch):
    calls: list = []

    class FakeRun:
        def log(self, values, step):
            calls.append(("log", step, dict(values)))

        def finish(self):
            calls.append(("finish",))

    fake = types.ModuleType("wandb")
    fake.util = types.SimpleNamespace(generate_id=lambda: "abc123")
    fake.init = lambda **kw: calls.append(("init", kw)) or FakeRun()
    monkeypatch.setitem(sys.modules, "wandb", fake)
    data, feats = toy
    run = tmp_path / "translator"
    config = load_config("small", **{**TRANSLATOR_TINY, "steps": 2, "eval_every": 0})
    train_translator(data, feats, run, config=config, curve=False, device="cpu", wandb=True)
    init = calls[0][1]
    assert init["id"] == "abc123" and init["name"] == "translator" and init["config"]["hidden"] == 16
    assert (run / WANDB_ID_FILE).read_text().strip() == "abc123"
    logged = [c for c in calls if c[0] == "log"]
    assert logged[0][1] == 2 and {"train/loss", "train/lr", "train/steps_per_s"} <= set(logged[0][2])
    assert calls[-1] == ("finish",)
    # --resume continues the same wandb run (the id the folder holds), not a new one
    fake.util.generate_id = lambda: "other"
    calls.clear()
    train_translator(data, feats, run, config=config, curve=False, device="cpu", wandb=True,
                     resume=run / "checkpoint.pt", steps=4)
    assert calls[0][1]["id"] == "abc123" and calls[0][1]["resume"] == "allow"


@pytest.mark.parametrize("verb", ["train-agent", "train-translator"])
def test_wandb_flag_without_wandb_is_one_line(verb, tmp_path):
    if importlib.util.find_spec("wandb") is not None:
        pytest.skip("wandb is installed here")
    args = ["--data", tmp_path] if verb == "train-translator" else []
    proc = subprocess.run([sys.executable, "-m", "syfis.cli.app", verb, "--wandb", *map(str, args)],
                          capture_output=True, text=True, timeout=120, cwd=REPO,
                          env={**os.environ, "PYTHONPATH": str(REPO), "COLUMNS": "200"})
    assert proc.returncode == 1
    assert proc.stderr.strip() == \
        "error: --wandb needs the wandb package: pip install wandb (then wandb login)"
