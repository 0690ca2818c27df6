"""`syfis info` — the version report a user pastes into a bug report."""

from __future__ import annotations

import importlib.metadata as md
import platform
import sys

import typer

from syfis import __version__
from syfis.cli.common import console


def _version(dist: str) -> str:
    try:
        return md.version(dist)
    except md.PackageNotFoundError:
        return "not installed"


def collect() -> dict[str, str]:
    report = {"syfis": __version__, "python": f"{sys.version.split()[0]} ({platform.platform()})"}
    try:
        import torch

        cuda = torch.cuda.is_available()
        report["torch"] = torch.__version__
        report["cuda"] = f"available ({torch.cuda.get_device_name(0)})" if cuda else "not available"
    except Exception as e:  # a broken torch install is exactly what this report must show
        report["torch"] = f"import failed: {e}"
    if "torch" in sys.modules:  # torchvision and open_clip import only beside a working torch
        from syfis.features.vision_stack import stack_report

        report.update(stack_report())
    else:
        report["torchvision"] = _version("torchvision")
        report["open_clip_torch"] = _version("open_clip_torch")
    from syfis.motion.nlp import spacy_report

    report.update(spacy_report())
    for dist in ("pyarrow", "numpy", "pandas", "h5py", "typer", "rich"):
        report[dist] = _version(dist)
    return report


def register(app: typer.Typer) -> None:
    @app.command("info")
    def info() -> None:
        """Print versions of syfis, Python, torch (and CUDA), open_clip, spaCy and its model, pyarrow."""
        # plain "key  value" lines, not a table: a value is never cut to fit the terminal ("…"), and the
        # report pastes into a bug report as it is
        report = collect()
        width = max(map(len, report))
        console.print("syfis environment")
        for key, value in report.items():
            console.print(f"  {key:<{width}}  {value}", highlight=False, markup=False)
