"""The import contracts (pyproject.toml [tool.importlinter], run by .ci/run through .ci/lint_imports.py)
can fail: a tree with one planted import breaks exactly the contracts that forbid it, and the linter sees
the CLI (cli/ is syfis.cli), imports made inside functions, and imports made only for type checking.

Whether today's code keeps the contracts is .ci/run's job (one home); these tests check the checker.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

pytest.importorskip("importlinter")
try:
    import tomllib
except ImportError:  # Python 3.10: import-linter reads its config with tomli
    import tomli as tomllib

SCRIPT = REPO / ".ci" / "lint_imports.py"
CONTRACTS = {c["id"]: c["name"] for c in
             tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["importlinter"]
             ["contracts"]}


def _link_tree(src: Path, dst: Path, files: dict[str, str], prefix: str = "") -> None:
    """``dst`` mirrors ``src`` with links; ``files`` (paths relative to the top) are written instead."""
    dst.mkdir()
    for entry in src.iterdir():
        rel = prefix + entry.name
        if entry.name == "__pycache__" or rel in files:
            continue
        if entry.is_dir() and any(f.startswith(rel + "/") for f in files):
            _link_tree(entry, dst / entry.name, files, rel + "/")
        else:
            (dst / entry.name).symlink_to(entry)
    for rel, text in files.items():
        if rel.rpartition("/")[0] == prefix.rstrip("/"):
            (dst / rel.rpartition("/")[2]).write_text(text, encoding="utf-8")


def _lint(tmp_path: Path, files: dict[str, str]) -> str:
    """Lint a copy (of links) of this checkout's syfis/ and cli/ with ``files`` planted; the output."""
    tree = tmp_path / "tree"
    tree.mkdir()
    for top in ("syfis", "cli"):
        _link_tree(REPO / top, tree / top, {k[len(top) + 1:]: v for k, v in files.items()
                                            if k.startswith(top + "/")})
    done = subprocess.run([sys.executable, str(SCRIPT), "--tree", str(tree)], capture_output=True,
                          text=True, timeout=120, cwd=REPO)
    out = " ".join((done.stdout + done.stderr).split())
    assert done.returncode == 1, out[-3000:]
    return out


def _broken(out: str) -> set[str]:
    return {cid for cid, name in CONTRACTS.items() if f"{name} BROKEN" in out}


def test_a_lazy_translator_import_of_the_agent_breaks_its_contracts(tmp_path):
    probe = "def f():\n    from syfis.agent.config import AgentConfig\n\n    return AgentConfig\n"
    out = _lint(tmp_path, {"syfis/translator/probe.py": probe})
    assert "syfis.translator.probe -> syfis.agent.config" in out
    assert _broken(out) >= {"layers", "translator-not-agent"}


def test_a_type_only_import_of_the_cli_breaks_the_layers_and_makes_a_circle(tmp_path):
    """syfis.navigation.metrics importing the CLI under TYPE_CHECKING: the CLI
    (cli/eval_agent.py) imports it back."""
    source = (REPO / "syfis" / "navigation" / "metrics.py").read_text(encoding="utf-8")
    source += "\nfrom typing import TYPE_CHECKING\n\nif TYPE_CHECKING:\n    import syfis.cli.eval_agent\n"
    out = _lint(tmp_path, {"syfis/navigation/metrics.py": source})
    assert "syfis.navigation.metrics -> syfis.cli.eval_agent" in out
    assert _broken(out) >= {"layers", "no-circles"}


def test_evaluation_importing_training_indirectly_breaks_its_contract(tmp_path):
    """syfis.navigation.metrics (evaluation) -> a new helper -> syfis.agent.train: caught
    through the chain."""
    out = _lint(tmp_path, {"syfis/agent/helper.py": "import syfis.agent.train\n",
                           "syfis/agent/evaluate.py": (REPO / "syfis/agent/evaluate.py").read_text(
                               encoding="utf-8") + "\nimport syfis.agent.helper\n"})
    assert "evaluation-not-training" in _broken(out)
    assert "syfis.agent.helper -> syfis.agent.train" in out


def test_the_world_importing_navigation_or_features_importing_the_data_dir_breaks_the_layers(tmp_path):
    """The layers of the grouped packages: syfis.world is the bottom of the domain (navigation and the
    data dir stand on it) and the feature readers sit below syfis.data, so neither may look up."""
    graph = (REPO / "syfis" / "world" / "graph.py").read_text(encoding="utf-8")
    out = _lint(tmp_path, {
        "syfis/world/graph.py": graph + "\n\ndef _probe():\n    import syfis.navigation.env\n",
        "syfis/features/probe.py": "from syfis.data.datadir import DataDir\n",
    })
    assert "syfis.world is not allowed to import syfis.navigation" in out
    assert "syfis.world.graph -> syfis.navigation.env" in out
    assert "syfis.features is not allowed to import syfis.data" in out
    assert "syfis.features.probe -> syfis.data.datadir" in out
    # both packages already import the ones they now reach (navigation.env the world, data the readers)
    assert _broken(out) == {"layers", "no-circles"}
