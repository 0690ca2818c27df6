"""What a new user hits around `syfis build`'s output folder (issue 15 items 1, 9b, 12, 13), each as a
real `python -m syfis.cli.app` process: inspect after the README's augmentation step from another
directory, an empty build, two builds into one --out, and a full disk."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

from syfis.builder.output import OutputDir
from syfis.io.hashing import sha256_file

pytestmark = pytest.mark.slow


def syfis(*args: object, cwd: Path, prelude: str = "") -> subprocess.CompletedProcess:
    """``python -m syfis.cli.app ARGS`` in ``cwd``; ``prelude`` runs first in the same process (patches)."""
    code = "\n".join([prelude, "import sys", "from syfis.cli.app import main",
                      "sys.argv = ['syfis', *sys.argv[1:]]", "main()"])
    env = {**os.environ, "PYTHONPATH": str(REPO), "HF_HUB_OFFLINE": "1", "COLUMNS": "200"}
    return subprocess.run(
        [sys.executable, "-c", code, *map(str, args)], cwd=cwd, env=env, capture_output=True, text=True,
        timeout=300,
    )


def error_lines(proc: subprocess.CompletedProcess) -> list[str]:
    return [line for line in (proc.stdout + proc.stderr).splitlines() if line.startswith("error:")]


def test_inspect_after_paths_and_build_works_from_another_directory(tmp_path):
    """Item 1: the README's augmentation step, then inspect — from the build's folder and another one."""
    project, elsewhere = tmp_path / "project", tmp_path / "elsewhere"
    project.mkdir()
    elsewhere.mkdir()
    assert syfis("paths", "--num", "20", "--out", "aug_paths.json", cwd=project).returncode == 0
    built = syfis("build", "--split", "aug", "--trajectories", "aug_paths.json", "--out", "syfis-out",
                  cwd=project)
    assert built.returncode == 0, built.stdout + built.stderr
    for cwd, out in ((project, "syfis-out"), (elsewhere, "../project/syfis-out")):
        samples = syfis("inspect", out, "--samples", "3", cwd=cwd)
        assert samples.returncode == 0, samples.stdout + samples.stderr
        assert "empty instruction list" not in samples.stdout + samples.stderr
        html = syfis("inspect", out, "--html", "r.html", cwd=cwd)
        assert html.returncode == 0, html.stdout + html.stderr
        assert (cwd / "r.html").stat().st_size > 10_000
    info = json.loads((project / "syfis-out" / "meta" / "info.json").read_text())
    entry = info["splits"]["aug"]
    # inputs: checksums plus paths resolved at build time, relative to the dataset or ~/…
    assert entry["inputs"]["trajectories"]["file"] == (project / "aug_paths.json").resolve().as_posix()
    assert entry["inputs"]["trajectories"]["sha256"] == sha256_file(project / "aug_paths.json")
    assert entry["inputs"]["landmark_table"]["file"] == "landmarks/annotations.parquet"
    assert entry["config"]["out"] == "."
    home = str(Path.home())
    for shared in ("meta/info.json", "README.md"):
        text = (project / "syfis-out" / shared).read_text()
        assert f'"{home}/' not in text and f"{home}/" not in text, f"{shared} names the home directory"
    assert entry["inputs"]["data_dir"].startswith("~/")  # the sample world lives under ~/.cache

    # a folder of a schema this syfis does not read: one clear line, not a misreading
    info["schema_version"] = "syfis.dataset/9"
    (project / "syfis-out" / "meta" / "info.json").write_text(json.dumps(info))
    newer = syfis("inspect", "syfis-out", cwd=project)
    assert newer.returncode == 1
    [line] = error_lines(newer)
    assert "schema version 'syfis.dataset/9' is not one this syfis reads (syfis.dataset/1)" in line


def test_a_build_with_no_rows_fails_unless_allowed(tmp_path):
    """Item 9b: an annotations folder without a single box gives 0 rows: loud, exit 1, --allow-empty."""
    (tmp_path / "no_boxes").mkdir()
    args = ["build", "--split", "val_seen", "--detector", "annotations", "--annotations", "no_boxes",
            "--landmark-rule", "paper"]
    proc = syfis(*args, "--out", "out", cwd=tmp_path)
    assert proc.returncode == 1
    [line] = error_lines(proc)
    assert "wrote 0 rows" in line and "target_view_not_detected" in line and "--allow-empty" in line
    assert "(complete)" not in proc.stdout
    info = json.loads((tmp_path / "out" / "meta" / "info.json").read_text())
    assert info["splits"]["val_seen"]["rows"] == 0  # the record of what was dropped is still written
    allowed = syfis(*args, "--out", "out2", "--allow-empty", cwd=tmp_path)
    assert allowed.returncode == 0, allowed.stdout + allowed.stderr


def test_a_second_build_into_the_same_out_names_the_holder(tmp_path):
    """Item 12: while one build holds OUT (here: this test process), a second says who, in one line."""
    out = tmp_path / "out"
    with OutputDir(out).build_lock("train"):
        proc = syfis("build", "--split", "train", "--out", out, cwd=tmp_path)
        assert proc.returncode == 1
        [line] = error_lines(proc)
        assert f"is being built by pid {os.getpid()} on " in line and "split train" in line
        assert not (out / "data").exists()  # refused before any work
        # another split of the same folder is not blocked
        other = syfis("build", "--split", "val_seen", "--out", out, cwd=tmp_path)
        assert other.returncode == 0, other.stdout + other.stderr
    again = syfis("build", "--split", "train", "--out", out, cwd=tmp_path)  # the lock died with its holder
    assert again.returncode == 0, again.stdout + again.stderr
    # --shard-index builds of other shards run side by side; a whole-split build waits for none of them
    shards = tmp_path / "shards"
    with OutputDir(shards).build_lock("val_seen", 0):
        one = ["build", "--split", "val_seen", "--num-shards", "2", "--shard-index", "1"]
        other = syfis(*one, "--out", shards, cwd=tmp_path)
        assert other.returncode == 0, other.stdout + other.stderr
        whole = syfis("build", "--split", "val_seen", "--num-shards", "2", "--out", shards, cwd=tmp_path)
        assert whole.returncode == 1
        [line] = error_lines(whole)
        assert f"is being built by pid {os.getpid()} on " in line
    # temporary names are unique per process
    assert OutputDir(out).temp_path("train", 0, 1).name == f".train-00000-of-00001.parquet.{os.getpid()}.tmp"


# The N-th Parquet write fails as on a full filesystem.
DISK_FULL = """
import errno, pyarrow.parquet as pq
_write, _calls = pq.ParquetWriter.write_table, [0]
def _full(self, *a, **k):
    _calls[0] += 1
    if _calls[0] == {nth}:
        raise OSError(errno.ENOSPC, "No space left on device")
    return _write(self, *a, **k)
pq.ParquetWriter.write_table = _full
"""


def test_disk_full_is_one_line_leaves_no_temporaries_and_resumes(tmp_path):
    """Item 13: ENOSPC mid-build: one line naming OUT and the space still needed; rerun resumes."""
    early = syfis("build", "--split", "train", "--out", "early", cwd=tmp_path,
                  prelude=DISK_FULL.format(nth=1))
    assert early.returncode == 1 and "Traceback" not in early.stderr  # the landmark table's write
    [line] = error_lines(early)
    assert "no space left on the device of early" in line and "rerun" in line
    assert not list((tmp_path / "early").rglob("*.tmp"))

    args = ["build", "--split", "train", "--num-shards", "3"]
    clean = syfis(*args, "--out", "clean", cwd=tmp_path)
    assert clean.returncode == 0, clean.stdout + clean.stderr
    # the shard stage: the landmark table is there, shard 0 completes, shard 1's first write fails
    args += ["--landmark-table", "clean/landmarks/annotations.parquet"]
    full = syfis(*args, "--out", "out", cwd=tmp_path, prelude=DISK_FULL.format(nth=2))
    assert full.returncode == 1
    assert "Traceback" not in full.stderr
    [line] = error_lines(full)
    assert "no space left on the device of out: the build needs about " in line and "rerun" in line
    data = tmp_path / "out" / "data"
    assert not list(data.glob(".*tmp")) and len(list(data.glob("train-*.parquet"))) == 1
    resumed = syfis(*args, "--out", "out", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert "resuming: 1 of 3 shards" in " ".join(resumed.stdout.split())
    names = sorted(p.name for p in (tmp_path / "clean" / "data").glob("*.parquet"))
    assert names == sorted(p.name for p in data.glob("*.parquet")) and len(names) == 3
    for name in names:
        assert sha256_file(data / name) == sha256_file(tmp_path / "clean" / "data" / name)
