"""``--device`` and the default preset: one rule for every verb that trains or evaluates a model.

``auto`` takes a GPU when torch sees one, else the CPU; ``cuda`` is "this process's GPU" (under torchrun,
rank ``LOCAL_RANK``'s own card); ``cuda:N`` names a card. Without ``--preset`` a training verb runs the
``paper`` preset on a GPU and ``small`` on the CPU, so the same command is both the quick CPU demo and
the paper's run on a GPU; the preset chosen is printed and saved in the run's config.
"""

from __future__ import annotations

import os
import re

from syfis.errors import SyfisError

DEVICE_HELP = ("auto (a GPU when torch sees one, else the CPU), cpu, cuda or cuda:N; under torchrun "
               "auto and cuda take each rank's own GPU (LOCAL_RANK).")
PRESET_HELP = "small (a CPU-sized model) or paper (BERT-base, the paper's values). Default: paper when " \
              "--device resolves to a GPU, small on the CPU."

_SPEC = re.compile(r"auto|cpu|cuda(?::(\d+))?")


def check_device(spec: str) -> str:
    """``spec`` lower-cased, or a one-line error naming what ``--device`` accepts."""
    norm = spec.strip().lower()
    if not _SPEC.fullmatch(norm):
        raise SyfisError(f"--device {spec!r}: use auto, cpu, cuda or cuda:N (N a GPU index)")
    return norm


def resolve_device(spec: str = "auto"):
    """The ``torch.device`` that ``--device spec`` means in this process (see the module docstring); a
    GPU becomes the current CUDA device, as NCCL collectives need."""
    import torch

    norm = check_device(spec)
    if norm == "cpu" or (norm == "auto" and not torch.cuda.is_available()):
        return torch.device("cpu")
    count = torch.cuda.device_count() if torch.cuda.is_available() else 0
    if count == 0:
        raise SyfisError(f"--device {spec}: torch sees no CUDA GPU (torch {torch.__version__}, "
                         f"CUDA build {torch.version.cuda or 'none'}); use --device cpu or auto")
    match = _SPEC.fullmatch(norm)
    if match and match.group(1) is not None:
        index = int(match.group(1))
        if index >= count:
            raise SyfisError(f"--device {spec}: torch sees {count} GPU(s), cuda:0 to cuda:{count - 1}")
    else:
        index = int(os.environ.get("LOCAL_RANK", "0")) % count
    torch.cuda.set_device(index)
    return torch.device("cuda", index)


def default_preset(preset: str | None, device) -> str:
    """``--preset``, or the preset ``device`` calls for: paper on a GPU, small on the CPU."""
    if preset is not None:
        return preset
    return "paper" if device.type == "cuda" else "small"
