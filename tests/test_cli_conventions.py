"""What every verb shares (docs/cli.md): help metavars, --resume, --threads, progress off a terminal,
stopping on SIGINT/SIGTERM with a checkpoint and a resume hint. Real processes where the user sees it."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from conftest import REPO, run_cli

# Verbs that run torch and so take --threads; the long ones also take --progress-every.
COMPUTE_VERBS = ("build", "landmarks", "train-translator", "eval-translator", "train-agent", "eval-agent")
LONG_VERBS = ("build", "landmarks", "train-translator", "train-agent")

ENV = {**os.environ, "COLUMNS": "200", "HF_HUB_OFFLINE": "1", "PYTHONPATH": str(REPO)}
# Hang guards, not speed limits: on the shared 2-core machine at load 15 a job takes minutes to import
# torch and reach its loop, and the old 120 s limits were what made these tests flaky under load.
HANG_S = 600


def _syfis(*args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "syfis.cli.app", *map(str, args)], capture_output=True,
                          text=True, env=ENV, cwd=REPO, timeout=HANG_S, **kw)


def _all_commands() -> list[tuple[str, ...]]:
    """Every verb of the app, as the words that reach it (e.g. ("vocab", "motion"))."""
    import typer

    from syfis.cli.app import app

    out: list[tuple[str, ...]] = []

    def walk(group, prefix):
        for name, cmd in sorted(group.commands.items()):
            if hasattr(cmd, "commands"):
                walk(cmd, (*prefix, name))
            else:
                out.append((*prefix, name))

    walk(typer.main.get_command(app), ())
    return out


@pytest.fixture(scope="module")
def helps() -> dict[tuple[str, ...], str]:
    return {words: _syfis(*words, "--help").stdout for words in [(), *_all_commands()]}


def test_help_shows_no_bool_placeholders_and_flags_take_no_value(helps):
    assert len(helps) >= 15 and ("vocab", "motion") in helps
    for words, text in helps.items():
        assert "Usage:" in text, words
        assert "<bool>" not in text, f"syfis {' '.join(words)} --help shows <bool>"
        assert "<list[" not in text, f"syfis {' '.join(words)} --help shows a python type"
    # a flag takes no value: `--blind-vision true` is refused, `--blind-vision` alone is the way
    line = next(x for x in helps[("train-translator",)].splitlines() if "--blind-vision" in x)
    assert re.search(r"--blind-vision\s+Zero", line), line


def test_resume_is_the_same_bare_flag_in_every_verb(helps):
    having = [w for w, text in helps.items() if "--resume" in text]
    assert ("train-agent",) in having and ("train-translator",) in having
    for words in having:
        line = next(x for x in helps[words].splitlines() if "--resume" in x)
        assert re.search(r"--resume\s+Continue the run in --out exactly", line), (words, line)


def test_every_compute_verb_documents_threads_and_the_long_ones_progress(helps):
    for verb in COMPUTE_VERBS:
        assert "--threads" in helps[(verb,)], verb
    for verb in LONG_VERBS:
        assert "--progress-every" in helps[(verb,)], verb


@pytest.mark.parametrize("args", [
    ("build", "--data-dir", "/nonexistent-syfis"),
    ("landmarks", "--data-dir", "/nonexistent-syfis", "--all-views"),
    ("train-translator", "--data", "/nonexistent-syfis", "--features", "/nonexistent-syfis.h5"),
    ("eval-translator", "/nonexistent-syfis.pt", "--data", "/nonexistent-syfis"),
    ("train-agent", "--data-dir", "/nonexistent-syfis"),
    ("eval-agent", "/nonexistent-syfis.pt", "--data-dir", "/nonexistent-syfis"),
])
def test_threads_reaches_torch_in_every_compute_verb(args, monkeypatch):
    import torch

    assert args[0] in COMPUTE_VERBS
    seen: list[int] = []
    monkeypatch.setattr(torch, "set_num_threads", seen.append)
    result = run_cli(*args, "--threads", "3")
    assert result.exit_code != 0  # the bad input is reported after the threads are set
    assert seen == [3], (args, result.output)


def test_default_threads_never_exceed_the_free_cores(monkeypatch):
    from syfis.cli import common

    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2, 3}, raising=False)
    monkeypatch.setattr(os, "getloadavg", lambda: (2.6, 1.0, 1.0))
    assert common.free_cores() == 1  # 4 cores, 2.6 busy: round(1.4) = 1
    assert common.default_threads(8) == 1
    monkeypatch.setattr(os, "getloadavg", lambda: (0.2, 0.0, 0.0))
    assert common.default_threads(8) == 4 and common.default_threads(2) == 2
    monkeypatch.setattr(os, "getloadavg", lambda: (9.0, 9.0, 9.0))
    assert common.default_threads(8) == 1  # never 0
    monkeypatch.setenv("OMP_NUM_THREADS", "6")  # the user's choice wins
    assert common.default_threads(6) == 6


# --- progress and interrupts, on the toy translator dataset and the tiny agent world -----------------

TINY_TRANSLATOR = {"hidden": 16, "embed": 8, "batch_size": 4, "eval_every": 0, "checkpoint_every": 0,
                   "log_every": 2}
LINE = re.compile(r"^train-translator: ([\d,]+)/([\d,]+) steps \(\d+%\), (?:[\d.]+|-) steps/s"
                  r"(?:, ETA (?:\d+:\d\d:\d\d|-:--:--))?")


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    from test_translator_toy import make_toy_dataset

    root = tmp_path_factory.mktemp("toy")
    data, feats = make_toy_dataset(root)
    cfg = root / "tiny.yaml"
    cfg.write_text("".join(f"{k}: {v}\n" for k, v in TINY_TRANSLATOR.items()))
    return data, feats, cfg


def test_piped_training_prints_plain_progress_lines_with_rate_and_eta(toy, tmp_path):
    data, feats, cfg = toy
    res = _syfis("train-translator", "--data", data, "--features", feats, "--preset", "small",
                 "--config", cfg, "--out", tmp_path / "run", "--steps", 30, "--threads", 1,
                 "--progress-every", 0.01)
    assert res.returncode == 0, res.stderr
    lines = [m for m in map(LINE.match, res.stdout.splitlines()) if m]
    assert len(lines) >= 2, res.stdout  # the start line and the end line at least
    assert lines[0].group(1) == "0" and lines[-1].group(1) == "30" and lines[-1].group(2) == "30"
    assert "\x1b[" not in res.stdout  # no terminal control codes in a log file
    assert re.search(r"30/30 steps \(100%\), [\d.]+ steps/s, ETA 0:00:00", res.stdout)


def test_piped_build_prints_landmark_and_shard_progress(tmp_path):
    res = _syfis("build", "--split", "train", "--out", tmp_path / "out", "--threads", 1,
                 "--progress-every", 0.01)
    assert res.returncode == 0, res.stderr
    views = re.findall(r"^annotations landmarks: ([\d,]+)/([\d,]+) views", res.stdout, re.M)
    trajs = re.findall(r"^build train: ([\d,]+)/([\d,]+) trajectories \(\d+%\), (?:[\d.]+|-) "
                       r"trajectories/s, ETA", res.stdout, re.M)
    assert views and trajs, res.stdout
    assert views[0][0] == "0" and views[-1][0] == views[-1][1] != "0"
    assert trajs[0][0] == "0" and trajs[-1][0] == trajs[-1][1] != "0"


def test_the_metrics_file_option_is_json_in_every_eval_verb(helps):
    for verb in ("eval-translator", "eval-agent"):
        assert re.search(r"--json\b.*<path>", helps[(verb,)]), verb


def _start(args: list) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "syfis.cli.app", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV, cwd=REPO)


def _signal_after(proc: subprocess.Popen, label: str, at_least: int, signum: int) -> tuple[str, str]:
    """Read progress lines until one of ``label`` says ``at_least`` are done, then send ``signum``;
    return stdout and stderr.

    A progress line is printed inside the loop's ``with StopOnSignal()``, so once one is seen the handler
    is installed and the signal is always sent — however long the job took to get there. (A wall-clock
    deadline here used to give up without signalling when the machine was loaded, leaving a 1M-step job
    to run into ``communicate``'s timeout.) Only a job that hangs is killed, by a watchdog, and fails.
    """
    pattern = re.compile(rf"^{label}: ([\d,]+)/")
    seen = []
    watchdog = threading.Timer(HANG_S, proc.kill)
    watchdog.start()
    try:
        for line in proc.stdout:
            seen.append(line)
            m = pattern.search(line)
            if m and int(m.group(1).replace(",", "")) >= at_least:
                proc.send_signal(signum)
                break
        else:
            pytest.fail(f"the job ended (rc {proc.wait()}) before it was signalled:\n" + "".join(seen)
                        + proc.stderr.read())
        out, err = proc.communicate()
    finally:
        watchdog.cancel()
    return "".join(seen) + out, err


def test_sigterm_saves_the_translator_and_the_hint_resumes_it(toy, tmp_path):
    from syfis.translator.checkpoint import load_checkpoint

    data, feats, cfg = toy
    run = tmp_path / "run"
    args = ["train-translator", "--data", data, "--features", feats, "--preset", "small", "--config", cfg,
            "--out", run, "--steps", 1_000_000, "--threads", 1, "--progress-every", 0.02]
    proc = _start(args)
    out, err = _signal_after(proc, "train-translator", 3, signal.SIGTERM)
    assert proc.returncode == 128 + signal.SIGTERM, err
    m = re.search(r"stopped: interrupted by SIGTERM: saved (\S+) \(step (\d+) of 1000000\); resume with: "
                  r"(syfis train-translator .* --resume)$", err.strip())
    assert m, err
    saved, step = Path(m.group(1)), int(m.group(2))
    assert saved == run / "checkpoint.pt" and step >= 3
    assert load_checkpoint(saved)["step"] == step  # every step done was kept
    assert str(run) in m.group(3) and "Traceback" not in err

    # the printed command resumes (here with a nearer --steps)
    res = _syfis(*args[:-6], "--steps", step + 3, "--threads", 1, "--resume")
    assert res.returncode == 0, res.stderr
    assert load_checkpoint(run / "checkpoint.pt")["step"] == step + 3


def test_ctrl_c_saves_the_agent_and_resume_continues(tmp_path):
    from test_env import tiny_world

    from syfis.agent.checkpoint import load_checkpoint

    data = tiny_world(tmp_path / "data")
    cfg = tmp_path / "tiny.yaml"
    tiny = {"hidden": 32, "heads": 4, "intermediate": 64, "la_layers": 1, "vl_layers": 1, "max_positions": 64,
            "batch_size": 2, "lr": 1e-3, "log_every": 1, "eval_every": 0, "checkpoint_every": 100000,
            "rl_weight": 0.0}
    cfg.write_text("".join(f"{k}: {v}\n" for k, v in tiny.items()))
    run = tmp_path / "run"
    args = ["train-agent", "--data-dir", data.root, "--config", cfg, "--out", run, "--iters", 90000,
            "--threads", 1, "--progress-every", 0.02]
    proc = _start(args)
    out, err = _signal_after(proc, "train-agent", 2, signal.SIGINT)
    assert proc.returncode == 128 + signal.SIGINT, err
    m = re.search(r"interrupted by SIGINT: saved (\S+) \(iteration (\d+) of 90000\); resume with: "
                  r"syfis train-agent .* --resume$", err.strip())
    assert m, err
    done = int(m.group(2))
    assert Path(m.group(1)) == run / "latest.pt" and load_checkpoint(run / "latest.pt")["iteration"] == done
    # the resumed run starts where the first stopped (its first progress line says so) and goes on
    proc = _start([*args, "--resume"])
    out, err = _signal_after(proc, "train-agent", done + 1, signal.SIGTERM)
    first = re.search(r"train-agent: ([\d,]+)/90,000", out)
    assert first and int(first.group(1).replace(",", "")) == done, out
    again = re.search(r"interrupted by SIGTERM: saved \S+ \(iteration (\d+) of 90000\)", err)
    assert proc.returncode == 128 + signal.SIGTERM and again, err
    assert load_checkpoint(run / "latest.pt")["iteration"] == int(again.group(1)) > done


def test_an_annotations_build_never_imports_torch_and_passes_threads_on(tmp_path):
    # Importing torch only to set its threads cost 1.7 s of a 3 s sample-world build; a build that needs
    # no CLIP hands --threads to torch through OMP_NUM_THREADS, read when (if ever) torch is imported.
    code = (
        "import os, sys\n"
        "from typer.testing import CliRunner\n"
        "from syfis.cli.app import app\n"
        "r = CliRunner().invoke(app, ['build', '--split', 'val_seen', '--out', 'out', '--threads', '3'])\n"
        "assert r.exit_code == 0, r.output\n"
        "assert 'torch' not in sys.modules, 'torch imported'\n"
        "assert os.environ['OMP_NUM_THREADS'] == '3', os.environ.get('OMP_NUM_THREADS')\n"
        "print('ok')\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300, env={**env, "HF_HUB_OFFLINE": "1"})
    assert done.returncode == 0 and done.stdout.strip().endswith("ok"), done.stdout + done.stderr


@pytest.mark.parametrize("verb, target, kept", [
    ("build", "syfis.builder.run_build", "complete shards"),
    ("landmarks", "syfis.landmarks.detect", "views detected so far"),
])
def test_ctrl_c_in_build_and_landmarks_says_what_is_kept(verb, target, kept, monkeypatch, tmp_path):
    # click's bare "Aborted!" told the user nothing; the stop names what survives and how to go on.
    import importlib

    module, name = target.rsplit(".", 1)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(importlib.import_module(module), name, interrupted)
    args = ["--split", "val_seen"]
    args += ["--out", tmp_path / "out"] if verb == "build" else ["--detector", "annotations"]
    monkeypatch.chdir(tmp_path)
    result = run_cli(verb, *args)
    assert result.exit_code == 130, result.output
    assert "interrupted by SIGINT" in result.output and kept in result.output
    assert "rerun the same command" in result.output
