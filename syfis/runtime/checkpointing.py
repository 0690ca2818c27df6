"""What every syfis checkpoint does the same way: one ``torch.save`` file written to a temporary name and
renamed (a partial file is never mistaken for a checkpoint), loading with clear errors, shape-checked
weights, and the RNG states that make a resumed run continue exactly.

Every weights file is read with ``torch.load(weights_only=True)`` or as ``.safetensors``, so a file from
someone else can hold tensors and plain values but never run code: checkpoints therefore store only
tensors, numbers, strings, lists and dicts (RNG states included, see :func:`rng_state`).

Each model's own module (``syfis.translator.checkpoint``, ``syfis.agent.checkpoint``) decides what its
checkpoint dict holds.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import pickle
import random
import re
from pathlib import Path

import numpy as np
import torch

from syfis.errors import DataError


def rng_state() -> dict:
    """This process's torch, numpy and Python RNG states, as a tensor and plain values (numpy's own state
    holds an array, which a weights-only load refuses)."""
    numpy = np.random.get_state(legacy=False)
    numpy = {**numpy, "state": {"key": numpy["state"]["key"].tolist(), "pos": int(numpy["state"]["pos"])}}
    version, internal, gauss = random.getstate()
    return {"torch": torch.get_rng_state(), "numpy": numpy, "python": [version, list(internal), gauss]}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    numpy = state["numpy"]
    if isinstance(numpy, tuple):  # a checkpoint from before the plain-list states
        np.random.set_state(numpy)
    else:
        key = np.asarray(numpy["state"]["key"], dtype=np.uint32)
        np.random.set_state({**numpy, "state": {"key": key, "pos": numpy["state"]["pos"]}})
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))


def training_state(model: torch.nn.Module, optimizer: torch.optim.Optimizer | None,
                   rng: list[dict] | None = None, extra: dict | None = None) -> dict:
    """The entries every checkpoint dict ends with: weights, optimizer state, RNG states (one per rank;
    default: this process's) and free-form extras."""
    return {
        "model": model.state_dict(),
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "rng": rng if rng is not None else [rng_state()],
        "extra": extra or {},
    }


def save_checkpoint_file(path: str | Path, ckpt: dict) -> Path:
    """Write ``ckpt`` to ``path`` atomically (temporary name, then ``os.replace``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(ckpt, tmp)
    os.replace(tmp, path)
    return path


SAFETENSORS = ".safetensors"


def read_weights(path: str | Path, how_to_make: str, what: str = "checkpoint") -> object:
    """What a weights file holds, read without running any code: a ``.safetensors`` file (a flat dict of
    tensors) or a ``torch.save`` file loaded with ``weights_only=True``. Every failure is one
    :class:`DataError` naming the file; ``what`` names it in the message, ``how_to_make`` is the hint."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "", f"{what} not found", how_to_make)
    if path.suffix == SAFETENSORS:
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        try:
            return load_file(path, device="cpu")
        except (SafetensorError, OSError, ValueError) as e:
            raise DataError(path, "", f"cannot read this .safetensors file, it is damaged or truncated ({e})",
                            f"copy it again, or {how_to_make}") from None
    with path.open("rb") as f:
        head = f.read(4)
    # torch.save writes a zip archive (legacy files: a pickle, first byte 0x80); anything else would
    # reach the unpickler and fail with a message about its opcodes ("invalid literal for int()")
    if not (head.startswith(b"PK\x03\x04") or head[:1] == b"\x80"):
        raise DataError(path, "", f"not a {what} file: it begins with {head!r}, a torch {what} "
                        f"is a zip archive (PK...) or a {SAFETENSORS} file", how_to_make)
    try:
        with _legacy_rng_arrays():
            return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        # torch says "Weights only load failed" also for a damaged file; a refused object is "unsupported"
        if "Weights only load failed" not in str(e) or "nsupported" not in str(e):
            raise _damaged(path, e, how_to_make) from None
        # torch names the refused object ("unsupported GLOBAL posix.system"); say which, in one line
        found = re.search(r"GLOBAL (\S+)", str(e))
        obj = f" ({found.group(1)})" if found else ""
        raise DataError(path, "", f"the file holds a Python object{obj} besides tensors and plain values; "
                        "syfis loads weights without running code, so it refuses the file",
                        f"if you trust its source, re-save just its tensors (torch.save(state_dict) or "
                        f"{SAFETENSORS}), or {how_to_make}") from None
    except Exception as e:  # torch raises many types for a damaged file
        raise _damaged(path, e, how_to_make) from None


def _legacy_rng_arrays():
    """Checkpoints written before RNG states were plain lists hold numpy's state as an array: allow the
    numpy array type and its reconstructor (data only, no callable of the file's choosing, as torch's
    own documentation allows), under both the numpy 2 and the numpy 1 module names."""
    safe_globals = getattr(torch.serialization, "safe_globals", None)  # torch >= 2.5
    if safe_globals is None:
        return contextlib.nullcontext()
    try:
        from numpy._core.multiarray import _reconstruct
    except ImportError:  # numpy 1
        from numpy.core.multiarray import _reconstruct
    allowed = [_reconstruct, (_reconstruct, "numpy.core.multiarray._reconstruct"), np.ndarray, np.dtype,
               type(np.dtype(np.uint32))]
    return safe_globals(allowed)


def _damaged(path: Path, e: Exception, how_to_make: str) -> DataError:
    first = str(e).strip().splitlines()[0] if str(e).strip() else ""
    return DataError(path, "", f"cannot read checkpoint, the file is damaged or truncated "
                     f"({type(e).__name__}: {first})", f"copy it again, or {how_to_make}")


def load_checkpoint_file(path: str | Path, fmt: str, kind: str, how_to_make: str) -> dict:
    """The checkpoint dict at ``path``, checked to carry ``"format": fmt``.

    ``kind`` names the checkpoint in the error ("not a syfis agent checkpoint"), ``how_to_make`` is its hint.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "", "checkpoint not found")
    ckpt = read_weights(path, how_to_make)
    if not isinstance(ckpt, dict) or ckpt.get("format") != fmt:
        raise DataError(path, "", f"not a syfis {kind} checkpoint", how_to_make)
    return ckpt


def state_digest(state: dict[str, torch.Tensor]) -> str:
    """A digest of tensors by name, dtype, shape and bytes: the identity of a set of weights (the text
    encoder a translator was pre-trained on, compared with the language branch an agent starts from)."""
    h = hashlib.sha256()
    for key in sorted(state):
        t = state[key].detach().cpu().contiguous()
        h.update(f"{key}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return "sha256:" + h.hexdigest()[:32]


def load_state_checked(model: torch.nn.Module, state: dict, source: str, strict: bool) -> tuple[list, list]:
    """Load ``state`` after checking every shared tensor's shape; a mismatch names the tensor.

    Returns (keys of the model not in ``state``, keys of ``state`` not in the model); with ``strict``
    both must be empty.
    """
    own = model.state_dict()
    for key, value in state.items():
        if key in own and tuple(own[key].shape) != tuple(value.shape):
            raise DataError(
                source,
                key,
                f"tensor has shape {tuple(value.shape)} but the model's is {tuple(own[key].shape)}",
                "the checkpoint was made with another config (hidden size, layers, vocabulary "
                "or feature dimension)",
            )
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    if strict and (missing or unexpected):
        what = f"missing {missing[:3]}" if missing else f"unexpected {unexpected[:3]}"
        raise DataError(source, "", f"checkpoint tensors do not match the model: {what}",
                        "the checkpoint was made by another version of the model code; retrain it")
    model.load_state_dict(state, strict=False)
    return missing, unexpected
