"""The README's install routes: a CPU-only route beside the default one, and the truth about CI's torch."""

from __future__ import annotations

import re

from conftest import REPO


def test_readme_has_a_two_command_cpu_route_and_names_what_ci_installs():
    readme = (REPO / "README.md").read_text()
    ci = (REPO / ".ci" / "run").read_text()
    cpu = re.search(r"```bash\n# 1\. CPU[^\n]*\n(.+?)\n\n# 2\.[^\n]*\n(.+?)\n```", readme, re.S)
    assert cpu, "README: a CPU block with two numbered commands"
    first, second = cpu.group(1), cpu.group(2)
    assert first.startswith("pip install torch torchvision --index-url https://download.pytorch.org/whl/cpu")
    assert "pip install -e ." in first and second == 'pip install -e ".[test]" && pytest'
    # the default route stays the plain PyPI install (the CUDA build a GPU user wants)
    assert "pip install -e . && syfis build --split train" in readme
    # the pins the README says CI uses are the ones .ci/run installs
    pins = re.search(r"pip install -q (torch==\S+) (torchvision==\S+)", ci)
    assert pins, ".ci/run pins torch"
    assert f"`{pins.group(1)} {pins.group(2)}`" in readme
