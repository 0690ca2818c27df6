#!/usr/bin/env python3
"""Run the import-linter contracts of pyproject.toml ([tool.importlinter]) over syfis *and* its CLI.

The CLI lives in the top-level folder cli/ but installs as syfis.cli (pyproject's package-dir), and
import-linter finds a package's modules by walking its folder, so it would never see syfis.cli. This
script lays out a throw-away view in a temporary folder — syfis/ whose entries link to the real ones,
plus syfis/cli linking to cli/ — and lints that view. Nothing is copied; the contracts stay in
pyproject.toml. Usage: python .ci/lint_imports.py [--verbose] [--show-timings] [--tree DIR]
(``--tree``: lint another checkout's syfis/ and cli/, e.g. an older commit, against these contracts).
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def make_view(root: Path, repo: Path = REPO) -> Path:
    """``root/syfis``: links to every entry of ``repo/syfis`` and ``cli`` -> ``repo/cli``."""
    view = root / "syfis"
    view.mkdir()
    for entry in (repo / "syfis").iterdir():
        if entry.name != "__pycache__":
            (view / entry.name).symlink_to(entry)
    (view / "cli").symlink_to(repo / "cli")
    return view


def main(argv: list[str]) -> int:
    from importlinter.cli import lint_imports

    tree = Path(argv[argv.index("--tree") + 1]).resolve() if "--tree" in argv else REPO
    with tempfile.TemporaryDirectory(prefix="syfis-imports-") as tmp:
        make_view(Path(tmp), tree)
        # lint_imports puts the working directory first on sys.path: the view must be found before the
        # repository (whose syfis/ has no cli/) and before an editable install's finder
        os.chdir(tmp)
        return lint_imports(config_filename=str(REPO / "pyproject.toml"), no_cache=True,
                            verbose="--verbose" in argv, show_timings="--show-timings" in argv)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
