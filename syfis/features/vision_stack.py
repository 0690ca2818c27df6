"""Importing torchvision and open_clip, and saying plainly when they cannot be imported with this torch.

torch and torchvision are built in pairs: a CPU torch from PyTorch's CPU index beside a CUDA torchvision
from PyPI (or another torch version's) fails on import with ``RuntimeError: operator torchvision::nms does
not exist``, deep inside open_clip. The CLIP verbs and ``syfis info`` go through this module, so that the
user reads what is wrong and the command that fixes it (README, "CPU-only machine").
"""

from __future__ import annotations

import importlib
import importlib.metadata as md
from types import ModuleType

from syfis.errors import SyfisError

TORCH_INDEX = "https://download.pytorch.org/whl"


def torch_index() -> str:
    """The PyTorch index that serves the installed torch's build (CPU or CUDA x.y)."""
    import torch

    cuda = torch.version.cuda
    return f"{TORCH_INDEX}/cu{cuda.replace('.', '')}" if cuda else f"{TORCH_INDEX}/cpu"


def _version(dist: str) -> str:
    try:
        return md.version(dist)
    except md.PackageNotFoundError:
        return "not installed"


def broken_pair_message(module: str, error: BaseException) -> str:
    """One line: which import failed with which torch and torchvision, and the reinstall that fixes it."""
    import torch

    first = (str(error).strip().splitlines() or [""])[0]
    base = torch.__version__.split("+")[0]
    return (f"{module} cannot be imported with torch {torch.__version__} and torchvision "
            f"{_version('torchvision')} ({type(error).__name__}: {first}): torch and torchvision must come "
            f"from the same build (a CPU torch with a CUDA torchvision cannot load its operators); fix: "
            f"pip install --force-reinstall torch=={base} torchvision --index-url {torch_index()}")


def import_checked(module: str) -> ModuleType:
    """``module`` (``torchvision`` or ``open_clip``), or a :class:`SyfisError` saying why it cannot be
    imported with this torch and how to fix it."""
    import torch  # noqa: F401  (a broken torch itself fails here, with its own message)

    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        if e.name == module:
            raise SyfisError(f"{module} is not installed (pip install {_dist(module)})") from None
        raise SyfisError(broken_pair_message(module, e)) from None
    except (ImportError, RuntimeError, OSError, AttributeError) as e:
        raise SyfisError(broken_pair_message(module, e)) from None


def import_open_clip() -> ModuleType:
    """open_clip, imported through :func:`import_checked` (torchvision first: that is what breaks)."""
    import_checked("torchvision")
    return import_checked("open_clip")


def stack_report() -> dict[str, str]:
    """``syfis info``'s lines for torchvision and open_clip: the version, or what is broken and the fix."""
    report = {}
    for module, dist in (("torchvision", "torchvision"), ("open_clip", "open_clip_torch")):
        try:
            import_checked(module)
            report[dist] = _version(dist)
        except SyfisError as e:
            report[dist] = f"{_version(dist)}, BROKEN: {e}"
    return report


def _dist(module: str) -> str:
    return {"open_clip": "open_clip_torch"}.get(module, module)
