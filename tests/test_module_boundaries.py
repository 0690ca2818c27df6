"""Evaluation stands on its own: its modules import with every training module blocked, and the
translator's module entry point is the CLI's own front end (no second argument parser)."""

from __future__ import annotations

import ast
import os
import subprocess
import sys

from conftest import REPO

TRAINING = ("syfis.agent.train", "syfis.translator.train")
EVALUATION = (
    "syfis.agent.evaluate",
    "syfis.translator.evaluate",
    "syfis.translator.evaluate_split",
    "syfis.metrics",
)

BLOCK = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name in {blocked!r}:
            raise ImportError(f"evaluation imported training: {{name}}")
sys.meta_path.insert(0, Block())
"""


def _python(code: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO), "HF_HUB_OFFLINE": "1"}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=REPO,
                          timeout=120)


def test_evaluation_modules_import_with_training_blocked():
    imports = "\n".join(f"import {m}" for m in EVALUATION)
    proc = _python(BLOCK.format(blocked=TRAINING) + imports + "\nprint('ok')")
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-2000:]


def test_the_block_does_catch_a_training_import():
    """The blocker itself works (otherwise the test above could not fail)."""
    proc = _python(BLOCK.format(blocked=TRAINING) + "import syfis.translator.train")
    assert proc.returncode != 0 and "evaluation imported training: syfis.translator.train" in proc.stderr


def test_no_evaluation_source_mentions_a_training_module():
    """Also the lazy imports inside functions (the subprocess test sees only module-level ones)."""
    for module in (*EVALUATION, "syfis.cli.eval_agent", "syfis.cli.eval_translator"):
        parts = module.split(".")
        path = REPO / "cli" / f"{parts[-1]}.py" if parts[1] == "cli" else REPO.joinpath(*parts)
        path = path.with_suffix(".py")
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                assert node.module not in TRAINING, f"{path.name}:{node.lineno} imports {node.module}"
            elif isinstance(node, ast.Import):
                assert not {a.name for a in node.names} & set(TRAINING), f"{path.name}:{node.lineno}"


def test_translator_module_entry_is_the_cli_front_end():
    """`python -m syfis.translator.train --help` is `syfis train-translator --help` (same options)."""
    source = (REPO / "syfis" / "translator" / "train.py").read_text(encoding="utf-8")
    assert "argparse" not in source
    env = {**os.environ, "PYTHONPATH": str(REPO), "HF_HUB_OFFLINE": "1", "COLUMNS": "200"}
    via_module = subprocess.run([sys.executable, "-m", "syfis.translator.train", "--help"],
                                capture_output=True, text=True, env=env, cwd=REPO, timeout=120)
    via_cli = subprocess.run([sys.executable, "-m", "syfis.cli.app", "train-translator", "--help"],
                             capture_output=True, text=True, env=env, cwd=REPO, timeout=120)
    assert via_module.returncode == via_cli.returncode == 0, via_module.stderr
    def options(text: str) -> list[str]:
        return [line for line in text.splitlines() if "Usage:" not in line]

    assert options(via_module.stdout) == options(via_cli.stdout) and "--no-curve" in via_cli.stdout
