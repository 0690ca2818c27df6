"""Advice that must be true (issue 20 items 8-10), each met as a user meets it: a real ``syfis`` process,
its output in a pipe, and the command it advises run as given."""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

ENV = {**os.environ, "COLUMNS": "80", "PYTHONPATH": str(REPO), "HF_HUB_OFFLINE": "1"}


def _syfis(*args, cwd: Path = REPO, prelude: str = "", env: dict | None = None
           ) -> subprocess.CompletedProcess:
    """``syfis ARGS`` with stdout and stderr in pipes (80 columns, as a pipe gets); ``prelude`` runs first."""
    code = "\n".join([prelude, "import sys", "from syfis.cli.app import main",
                      "sys.argv = ['syfis', *sys.argv[1:]]", "main()"])
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True,
                          env={**ENV, **(env or {})}, cwd=cwd, timeout=600)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A sample-world val_seen build (its landmark table in OUT/landmarks)."""
    out = tmp_path_factory.mktemp("advice") / "out"
    res = _syfis("build", "--split", "val_seen", "--num-shards", 2, "--out", out)
    assert res.returncode == 0, res.stderr
    return out


# --- item 9: the exact rebuild command, --landmark-table, Ctrl-C ----------------------------------------


def test_validate_prints_the_exact_rebuild_command_and_one_line_per_problem(built, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(built, out)
    shard = sorted((out / "data").glob("val_seen-*.parquet"))[0]
    shard.write_bytes(shard.read_bytes()[:100])
    res = _syfis("inspect", out, "--validate", cwd=tmp_path)
    assert res.returncode == 1
    lines = res.stderr.splitlines()
    # item 10: in a pipe (80 columns) every problem is still one whole line
    unreadable = [ln for ln in lines if "unreadable Parquet" in ln]
    assert len(unreadable) == 1 and unreadable[0].startswith(f"data/{shard.name}: unreadable Parquet")
    assert unreadable[0].endswith("(rerun `syfis build` with the same --out; complete shards are kept, "
                                  "damaged ones rebuilt)"), unreadable
    [rebuild] = [ln for ln in lines if ln.startswith("rebuild val_seen: ")]
    command = rebuild[len("rebuild val_seen: "):]
    words = [os.path.expanduser(w) for w in shlex.split(command)]
    assert words[:4] == ["syfis", "build", "--split", "val_seen"] and f"--out {out}" in command
    assert "--num-shards 2" in command and "--detector annotations" in command
    # the advice works as printed: the damaged shard is rebuilt, the other one kept
    res = _syfis(*words[1:], cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "resuming: 1 of 2 shards" in " ".join(res.stdout.split())
    assert _syfis("inspect", out, "--validate", cwd=tmp_path).returncode == 0


def test_a_table_of_another_detector_names_the_flag_of_the_verb(built):
    table = built / "landmarks" / "annotations.parquet"
    res = _syfis("build", "--split", "val_seen", "--out", built, "--landmark-table", table, "--detector",
                 "annotations", "--top-k", 2)
    assert res.returncode == 1 and "Traceback" not in res.stderr
    [line] = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert "landmark table made by a different detector" in line
    assert "point `syfis build --landmark-table` (or `syfis landmarks --table`) at another file" in line
    assert "use another --table" not in line


# Ctrl-C as the second Parquet write begins: shard 0 is complete, shard 1 is a temporary.
CTRL_C = """
import pyarrow.parquet as pq
_write, _calls = pq.ParquetWriter.write_table, [0]
def _interrupted(self, *a, **k):
    _calls[0] += 1
    if _calls[0] == 2:
        raise KeyboardInterrupt
    return _write(self, *a, **k)
pq.ParquetWriter.write_table = _interrupted
"""


def test_ctrl_c_in_build_removes_its_temporary_shard(built, tmp_path):
    table = built / "landmarks" / "annotations.parquet"
    out = tmp_path / "out"
    args = ["build", "--split", "val_seen", "--num-shards", 2, "--landmark-table", table, "--out", out]
    res = _syfis(*args, prelude=CTRL_C)
    assert res.returncode == 130, res.stderr
    assert "the complete shards of val_seen" in " ".join(res.stderr.split())
    data = out / "data"
    assert not list(data.glob(".*.tmp")), sorted(p.name for p in data.iterdir())
    assert [p.name for p in data.glob("*.parquet")] == ["val_seen-00000-of-00002.parquet"]


# --- item 10: progress into a pipe, tables, lists ---------------------------------------------------------


def test_paths_in_a_pipe_prints_plain_lines_and_checks_num_first(tmp_path):
    res = _syfis("paths", "--num", 0, "--out", tmp_path / "p.json")
    assert res.returncode == 1
    assert res.stdout == "" and res.stderr.strip() == "error: --num must be at least 1, got 0"
    res = _syfis("paths", "--num", 3, "--out", tmp_path / "p.json")
    assert res.returncode == 0, res.stderr
    assert "━" not in res.stdout and "\x1b[" not in res.stdout  # no bar drawn into the pipe
    assert "shortest paths: 8/8 scans (100%)" in res.stdout


def test_build_summary_never_cuts_a_reason(built, tmp_path):
    res = _syfis("build", "--split", "val_seen", "--out", tmp_path / "out", "--landmark-table",
                 built / "landmarks" / "annotations.parquet")
    assert res.returncode == 0, res.stderr
    assert "…" not in res.stdout
    # folded over lines inside its cell, never cut: the reason's pieces are all there
    assert "target_view_has_no_land" in "".join(res.stdout.split())


def test_eval_agent_lists_skip_reasons_as_text_not_a_python_list(tmp_path):
    import torch
    from test_agent_train import TINY
    from test_env import grid_positions, tiny_world

    from syfis.agent.checkpoint import save_checkpoint
    from syfis.agent.config import AgentConfig
    from syfis.agent.model import NavigationAgent
    from syfis.text.tokenizer import WordTokenizer

    # no viewpoint has features: every episode is skipped
    everything = tuple(grid_positions("a")) + tuple(grid_positions("b"))
    data = tiny_world(tmp_path / "data", missing=everything[:-1])
    tok = WordTokenizer.build(["go right"])
    torch.manual_seed(0)
    ckpt = save_checkpoint(tmp_path / "a.pt", model=NavigationAgent(AgentConfig(**TINY), len(tok), 136),
                           optimizer=None, tokenizer=tok, iteration=0, translator=None,
                           features={"dim": 8, "file_dim": 8, "path": "tiny.h5"})
    res = _syfis("eval-agent", ckpt, "--data-dir", data.root)
    assert res.returncode == 1
    [line] = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert "can be navigated: " in line and "['" not in line and "skipped: a viewpoint reachable" in line
    json.dumps(line)  # a plain string


# --- item 8: disk full — every byte counted, what is said kept is kept ------------------------------------


# The N-th Parquet write fails as on a full filesystem (shard 0 completes, shard 1's first write fails).
DISK_FULL = """
import errno, pyarrow.parquet as pq
_write, _calls = pq.ParquetWriter.write_table, [0]
def _full(self, *a, **k):
    _calls[0] += 1
    if _calls[0] == 2:
        raise OSError(errno.ENOSPC, "No space left on device")
    return _write(self, *a, **k)
pq.ParquetWriter.write_table = _full
"""
# Prints the spill's size when the shard stage begins (an independent measure of what the spill takes).
MEASURE_SPILL = """
import sys
from pathlib import Path
import syfis.builder.pipeline as pl
_finish = pl._finish
def _measured(p, spill_dir, *a, **k):
    size = sum(f.stat().st_size for f in Path(spill_dir).rglob("*") if f.is_file())
    print(f"SPILL {size}", file=sys.stderr)
    return _finish(p, spill_dir, *a, **k)
pl._finish = _measured
"""
# The spill's first chunk reaches the disk, then the disk is full.
SPILL_FULL = """
import errno
import syfis.builder.spill as sp
_write = sp.SpillWriter.write
def _full(self, trajs):
    _write(self, trajs)
    raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
sp.SpillWriter.write = _full
"""


def _mib(text: str) -> float:
    value, unit = text.split()
    return float(value.replace(",", "")) * {"KiB": 1 / 1024, "MiB": 1.0, "GiB": 1024.0}[unit]


def test_disk_full_counts_the_spill_and_keeps_what_it_says(built, tmp_path):
    import re

    from syfis.builder.record import _size

    table = built / "landmarks" / "annotations.parquet"
    args = ["build", "--split", "train", "--num-shards", 3, "--landmark-table", table]
    measured = _syfis(*args, "--out", tmp_path / "clean", prelude=MEASURE_SPILL)
    assert measured.returncode == 0, measured.stderr
    spill = int(re.search(r"SPILL (\d+)", measured.stderr).group(1))
    res = _syfis(*args, "--out", tmp_path / "out", prelude=DISK_FULL)
    assert res.returncode == 1 and "Traceback" not in res.stderr
    [line] = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    found = re.search(r"needs about (.+?) \((.+?) for the shards of the ([\d,]+) trajectories still to "
                      r"write, (.+?) for its temporary spill in meta/\)", line)
    assert found, line
    total, shards, spilled = (_mib(found.group(i)) for i in (1, 2, 4))
    assert found.group(4) == _size(spill) and spill > 0  # the spill the rerun writes again is counted
    assert total == pytest.approx(shards + spilled, abs=0.11)
    # what it says is kept is what is there
    assert line.endswith("; kept: 1 complete shard(s) of train"), line  # its table lives outside OUT
    assert len(list((tmp_path / "out" / "data").glob("train-*.parquet"))) == 1
    assert not list((tmp_path / "out").rglob("*.tmp"))
    assert not list((tmp_path / "out" / "meta").glob(".spill-*"))


def test_disk_full_during_the_spill_gives_an_estimate_and_keeps_nothing_it_claims(tmp_path):
    out = tmp_path / "out"
    res = _syfis("build", "--split", "train", "--out", out, prelude=SPILL_FULL)
    assert res.returncode == 1 and "Traceback" not in res.stderr
    [line] = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert f"error: no space left on the device of {out} writing {out}/meta/.spill-" in line, line
    assert "its temporary spill (meta/.spill-*, removed) alone needs more than " in line
    assert "KiB" in line.split("needs more than ")[1].split(",")[0]  # a size, not "unknown"
    # nothing was complete: it says so, and the folder made for the build is gone
    assert line.endswith(f"nothing is kept ({out} was removed: no shard or landmark table was complete)")
    assert not out.exists()
