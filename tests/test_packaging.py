"""The wheel: syfis and its subpackages (the CLI as syfis.cli), the vocabularies, no top-level `cli`."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile

import pytest
from conftest import REPO

pytestmark = pytest.mark.slow  # an isolated build fetches setuptools: ~15 s


@pytest.fixture(scope="module")
def wheel_files(tmp_path_factory) -> set[str]:
    # Built from a copy of the tracked files: an in-tree build leaves build/ behind, whose stale copies
    # of deleted modules would otherwise end up in later wheels.
    tracked = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, text=True)
    if tracked.returncode != 0:
        pytest.skip("not a git checkout")
    src = tmp_path_factory.mktemp("src")
    for name in filter(None, tracked.stdout.split("\0")):
        if (REPO / name).is_file():
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, src / name)
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", str(src), "-w", str(out)],
        capture_output=True, text=True, timeout=600,
    )
    offline = ("NewConnectionError", "No matching distribution")
    if proc.returncode != 0 and any(s in proc.stderr for s in offline):
        pytest.skip("no package index to fetch the build backend from")
    assert proc.returncode == 0, proc.stderr[-3000:]
    [wheel] = out.glob("syfis-*.whl")
    with zipfile.ZipFile(wheel) as z:
        return set(z.namelist())


def test_no_top_level_cli_and_the_cli_is_syfis_cli(wheel_files):
    tops = {name.split("/")[0] for name in wheel_files}
    assert "cli" not in tops
    assert {t for t in tops if not t.startswith("syfis-")} == {"syfis"}
    assert "syfis/cli/app.py" in wheel_files and "syfis/cli/__init__.py" in wheel_files
    top_level = next(n for n in wheel_files if n.endswith(".dist-info/top_level.txt"))
    assert top_level.startswith("syfis-0.1.0.dist-info/")


def test_every_module_and_vocabulary_is_in_the_wheel(wheel_files):
    packages = sorted(p.parent for p in (REPO / "syfis").rglob("__init__.py"))
    assert len(packages) >= 8  # syfis and its subpackages (the CLI is checked below)
    for package in packages:
        for module in package.glob("*.py"):
            assert f"{module.relative_to(REPO).as_posix()}" in wheel_files
    for module in (REPO / "cli").glob("*.py"):
        assert f"syfis/cli/{module.name}" in wheel_files
    vocab = sorted(p.name for p in (REPO / "vocab").iterdir() if p.is_file())
    assert vocab and all(f"syfis-0.1.0.data/data/share/syfis/vocab/{v}" in wheel_files for v in vocab)
    assert "syfis/py.typed" in wheel_files
