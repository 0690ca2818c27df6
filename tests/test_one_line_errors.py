"""Tracebacks that must be one line (issue 20 items 7 and 11), each met as a user meets it: a real
``syfis`` process whose output folder, cache or torch/torchvision pair is broken."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from conftest import REPO

ENV = {**os.environ, "COLUMNS": "200", "PYTHONPATH": str(REPO), "HF_HUB_OFFLINE": "1"}
# sysfs refuses every new entry, also to root: a folder nobody can write (EPERM), on any Linux
UNWRITABLE = Path("/sys/syfis-cannot-write-here")

# What a CPU torch beside a CUDA torchvision does on `import torchvision`.
BROKEN_TORCHVISION = """
import sys
class _Broken:
    def find_spec(self, name, path=None, target=None):
        if name == "torchvision":
            raise RuntimeError("operator torchvision::nms does not exist")
sys.meta_path.insert(0, _Broken())
"""


def _syfis(*args, env: dict | None = None, prelude: str = "") -> subprocess.CompletedProcess:
    code = "\n".join([prelude, "import sys", "from syfis.cli.app import main",
                      "sys.argv = ['syfis', *sys.argv[1:]]", "main()"])
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True,
                          env={**ENV, **(env or {})}, cwd=REPO, timeout=600)


def _one_error(res: subprocess.CompletedProcess) -> str:
    assert res.returncode == 1 and "Traceback" not in res.stderr, res.stderr
    lines = [line for line in res.stderr.splitlines() if line.startswith("error")]
    assert len(lines) == 1, res.stderr
    assert "Traceback" not in res.stdout
    return lines[0]


needs_sysfs = pytest.mark.skipif(not Path("/sys/kernel").is_dir(), reason="needs Linux sysfs")


@needs_sysfs
@pytest.mark.parametrize("verb", ["build", "train-agent"])
def test_an_unwritable_out_is_one_line(verb, tmp_path):
    from test_env import tiny_world

    out = UNWRITABLE / "out"
    if verb == "build":
        res = _syfis("build", "--split", "val_seen", "--out", out)
    else:
        data = tiny_world(tmp_path / "data")
        res = _syfis("train-agent", "--data-dir", data.root, "--out", out, "--iters", 1)
    line = _one_error(res)
    assert line.startswith(f"error: cannot write {UNWRITABLE}: not permitted [Errno 1] (choose a writable "
                           "location (e.g. another --out) or fix its permissions)"), line


@needs_sysfs
@pytest.mark.parametrize("verb", [["build", "--split", "val_seen"], ["train-agent", "--iters", 1]])
def test_an_unwritable_cache_names_syfis_cache(verb, tmp_path):
    home = UNWRITABLE / "home"
    env = {"HOME": str(home), "SYFIS_CACHE": ""}
    line = _one_error(_syfis(*verb, "--out", tmp_path / "out", env=env))
    assert line == (f"error: cannot write the sample-world cache {home}/.cache/syfis (Operation not "
                    "permitted): set $SYFIS_CACHE to a writable folder, or pass --data-dir"), line


def _fix() -> str:
    index = f"cu{torch.version.cuda.replace('.', '')}" if torch.version.cuda else "cpu"
    base = torch.__version__.split("+")[0]
    return (f"fix: pip install --force-reinstall torch=={base} torchvision --index-url "
            f"https://download.pytorch.org/whl/{index}")


def test_a_broken_torch_torchvision_pair_is_named_by_the_clip_verbs_and_info(tmp_path):
    (tmp_path / "views").mkdir()
    res = _syfis("build", "--split", "val_seen", "--detector", "clip", "--views", tmp_path / "views",
                 "--out", tmp_path / "out", prelude=BROKEN_TORCHVISION)
    line = _one_error(res)
    assert line.startswith(f"error: torchvision cannot be imported with torch {torch.__version__} and "
                           "torchvision "), line
    assert "(RuntimeError: operator torchvision::nms does not exist): torch and torchvision must come " \
           "from the same build" in line and line.endswith(_fix())
    res = _syfis("landmarks", "--split", "val_seen", "--detector", "clip", "--views", tmp_path / "views",
                 "--table", tmp_path / "lm.parquet", prelude=BROKEN_TORCHVISION)
    assert "operator torchvision::nms does not exist" in _one_error(res)
    # syfis info: every line whole, and the broken pair said plainly with the same fix
    res = _syfis("info", prelude=BROKEN_TORCHVISION, env={"COLUMNS": "60"})
    assert res.returncode == 0, res.stderr
    lines = {line.split()[0]: line for line in res.stdout.splitlines()[1:]}
    assert "BROKEN: torchvision cannot be imported" in lines["torchvision"]
    assert lines["torchvision"].endswith(_fix()) and "BROKEN" in lines["open_clip_torch"]
    assert "…" not in res.stdout  # the platform and the fix are never cut to the terminal's width
    healthy = _syfis("info", env={"COLUMNS": "60"})
    assert healthy.returncode == 0 and "BROKEN" not in healthy.stdout and "…" not in healthy.stdout
