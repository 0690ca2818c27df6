"""Nothing ends "successfully" with (almost) nothing (issue 20 items 1-6), each met the way a user meets
it: a real ``syfis`` process, its exit status and its one warning or error line."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from conftest import REPO
from test_env import tiny_world

ENV = {**os.environ, "COLUMNS": "200", "PYTHONPATH": str(REPO), "HF_HUB_OFFLINE": "1"}


def _syfis(*args, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "syfis.cli.app", *map(str, args)], capture_output=True,
                          text=True, env=env or ENV, cwd=REPO, timeout=180)


def _one_error(res: subprocess.CompletedProcess) -> str:
    assert res.returncode == 1 and "Traceback" not in res.stderr, res.stderr
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    return lines[0]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return tiny_world(tmp_path_factory.mktemp("loud") / "data")


# --- item 2: an --aug file that adds no episode -----------------------------------------------------------


def test_aug_file_that_adds_no_episode_is_an_error(data, tmp_path):
    # what `syfis paths` writes: R2R records with "instructions": []
    records = json.loads(data.r2r_file("train").read_text())
    paths = tmp_path / "paths.json"
    paths.write_text(json.dumps([{**r, "instructions": []} for r in records]))
    out = tmp_path / "run"
    res = _syfis("train-agent", "--data-dir", data.root, "--aug", paths, "--out", out, "--iters", 1)
    line = _one_error(res)
    assert line.startswith(f"error: {paths}: no episode of this file can be trained on: 2 of 2 skipped "
                           "because episode does not match the data: empty instruction list"), line
    assert "a `syfis paths` file lists paths only" in line
    assert not out.exists() or not any(out.iterdir())


# --- item 3: non-positive budgets -------------------------------------------------------------------------


@pytest.mark.parametrize("iters", [-3, 0])
def test_train_agent_refuses_a_non_positive_iteration_budget(data, tmp_path, iters):
    out = tmp_path / "run"
    res = _syfis("train-agent", "--data-dir", data.root, "--out", out, "--iters", iters)
    line = _one_error(res)
    assert f"iters must be at least 1, got {iters} (--iters" in line, line
    assert not (out / "latest.pt").exists() and not (out / "best.pt").exists()


def test_train_translator_refuses_zero_steps(tmp_path):
    out = tmp_path / "run"
    res = _syfis("train-translator", "--data", tmp_path, "--features", tmp_path / "f.h5", "--out", out,
                 "--steps", 0)
    line = _one_error(res)
    assert "steps must be at least 1, got 0 (--steps" in line, line
    assert not (out / "checkpoint.pt").exists()
