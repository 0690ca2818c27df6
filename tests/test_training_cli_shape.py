"""One shape for both training verbs (issue 20 item 13): the same --device and default-preset rule, stated
in --help, and eval-agent --max-episodes; every check through a real `syfis` process."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import pytest
import torch
from conftest import REPO
from test_env import tiny_world
from test_translator_toy import make_toy_dataset

from syfis.agent.checkpoint import load_checkpoint
from syfis.agent.config import PRESETS as AGENT_PRESETS
from syfis.errors import SyfisError
from syfis.runtime.devices import check_device, default_preset, resolve_device
from syfis.translator.config import PRESETS as TRANSLATOR_PRESETS

VERBS = ("train-agent", "train-translator")
AGENT_TINY = {"hidden": 32, "heads": 4, "intermediate": 64, "la_layers": 1, "vl_layers": 1,
              "max_positions": 64, "batch_size": 2, "lr": 1e-3, "log_every": 1, "eval_every": 2,
              "checkpoint_every": 2, "rl_weight": 0.0}
TRANSLATOR_TINY = {"hidden": 16, "embed": 8, "batch_size": 4, "eval_every": 0, "checkpoint_every": 0,
                   "log_every": 1, "eval_max_examples": 16}


def syfis(*args, timeout: int = 240) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO), "COLUMNS": "400",
           "SYFIS_PROGRESS_SECONDS": "1000"}
    return subprocess.run([sys.executable, "-m", "syfis.cli.app", *map(str, args)], capture_output=True,
                          text=True, env=env, timeout=timeout, cwd=REPO)


def _option_help(help_text: str, option: str) -> str:
    """The help of ``option`` in a rich --help table (its rows joined), whitespace collapsed."""
    rows = [line.strip("│ ").strip() for line in help_text.splitlines()]
    out, inside = [], False
    for row in rows:
        if row.startswith("--"):
            inside = row.split()[0] == option
            row = row[len(option):] if inside else row
        if inside:
            out.append(row)
    return re.sub(r"\s+", " ", " ".join(out)).strip()


def test_both_verbs_state_the_same_device_and_preset_rule():
    helps = {verb: syfis(verb, "--help", timeout=120) for verb in VERBS}
    for proc in helps.values():
        assert proc.returncode == 0, proc.stderr
    device = {verb: _option_help(p.stdout, "--device") for verb, p in helps.items()}
    preset = {verb: _option_help(p.stdout, "--preset") for verb, p in helps.items()}
    assert device["train-agent"] == device["train-translator"]
    assert preset["train-agent"] == preset["train-translator"]
    assert "cuda:N" in device["train-agent"] and "[default: auto]" in device["train-agent"]
    assert "Default: paper when --device resolves to a GPU, small on the CPU" in preset["train-agent"]


@pytest.mark.parametrize("verb", VERBS)
def test_a_bad_device_is_one_line(verb):
    proc = syfis(verb, "--device", "gpu", *(("--data", "nowhere") if verb == "train-translator" else ()),
                 timeout=120)
    assert proc.returncode == 1
    assert proc.stderr.strip() == "error: --device 'gpu': use auto, cpu, cuda or cuda:N (N a GPU index)"


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without a GPU")
def test_cuda_without_a_gpu_is_one_line():
    proc = syfis("train-agent", "--device", "cuda:1", timeout=120)
    assert proc.returncode == 1 and len(proc.stderr.strip().splitlines()) == 1
    assert "--device cuda:1: torch sees no CUDA GPU" in proc.stderr and "--device cpu" in proc.stderr


def test_device_rule(monkeypatch):
    assert check_device(" CUDA:2 ") == "cuda:2"
    with pytest.raises(SyfisError, match="use auto, cpu, cuda or cuda:N"):
        check_device("cuda:x")
    assert resolve_device("cpu") == torch.device("cpu")
    # a pretend machine with 2 GPUs: auto and cuda take LOCAL_RANK's card, cuda:N the one named
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    monkeypatch.setattr(torch.cuda, "set_device", lambda index: None)
    monkeypatch.setenv("LOCAL_RANK", "3")
    assert resolve_device("auto") == resolve_device("cuda") == torch.device("cuda", 1)
    assert resolve_device("cuda:0") == torch.device("cuda", 0)
    with pytest.raises(SyfisError, match="torch sees 2 GPU"):
        resolve_device("cuda:2")
    assert default_preset(None, torch.device("cuda", 0)) == "paper"
    assert default_preset(None, torch.device("cpu")) == "small"
    assert default_preset("paper", torch.device("cpu")) == "paper"


@pytest.fixture(scope="module")
def agent_run(tmp_path_factory):
    """A one-iteration train-agent run without --preset, and its data dir."""
    root = tmp_path_factory.mktemp("agent_run")
    data = tiny_world(root / "world")
    cfg = root / "agent.json"
    cfg.write_text(json.dumps(AGENT_TINY))
    proc = syfis("train-agent", "--data-dir", data.root, "--config", cfg, "--out", root / "run",
                 "--iters", 1, "--device", "cpu")
    assert proc.returncode == 0, proc.stderr[-2000:]
    return data, root / "run", proc.stdout


def test_without_preset_the_cpu_runs_small(agent_run, tmp_path):
    # agent: the small preset's weight_decay (0), not the paper's (the config file leaves it)
    _, run, stdout = agent_run
    assert "preset small on cpu" in stdout
    saved = load_checkpoint(run / "latest.pt")["config"]
    small, paper = AGENT_PRESETS["small"], AGENT_PRESETS["paper"]
    assert small.weight_decay != paper.weight_decay and saved["weight_decay"] == small.weight_decay
    # translator: the small preset's generator input, where its default used to be the paper's
    toy, feats = make_toy_dataset(tmp_path / "toy")
    cfg = tmp_path / "translator.json"
    cfg.write_text(json.dumps(TRANSLATOR_TINY))
    proc = syfis("train-translator", "--data", toy, "--features", feats, "--config", cfg, "--out",
                 tmp_path / "translator", "--steps", 1, "--no-curve", "--device", "cpu")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "preset small on cpu" in proc.stdout
    saved = json.loads((tmp_path / "translator" / "config.json").read_text())
    assert saved["generator_input"] == TRANSLATOR_PRESETS["small"].generator_input != \
        TRANSLATOR_PRESETS["paper"].generator_input


def test_eval_agent_max_episodes(agent_run, tmp_path):
    data, run, _ = agent_run
    proc = syfis("eval-agent", run / "latest.pt", "--data-dir", data.root, "--max-episodes", 1,
                 "--json", tmp_path / "one.json", "--out", tmp_path / "one_pred.json")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads((tmp_path / "one.json").read_text())["episodes"] == 1
    # the first navigable instruction of the file: tiny_world's val_unseen runs 4_0 and 4_1 (3_0 is skipped)
    assert [p["instr_id"] for p in json.loads((tmp_path / "one_pred.json").read_text())] == ["4_0"]
    proc = syfis("eval-agent", "--predictions", tmp_path / "one_pred.json", "--data-dir", data.root,
                 "--max-episodes", 1)
    assert proc.returncode == 1 and "--max-episodes runs an agent CHECKPOINT" in proc.stderr
