"""The CLIP label-prompt embeddings, cached beside the landmark table.

The text side of the CLIP detector — one unit vector per label, from its synonyms' prompts — depends
only on the model (name and config), its weights, the vocabulary and the prompt template, yet on a CPU
encoding ViT-B-32's 686 prompts takes minutes of CPU: far longer than labelling every view from
precomputed features. So it is computed once and kept under ``<table>.labels/`` (next to
``<table>.parts/``), one ``.npz`` per key, with the key itself stored inside and compared on
reading: a file of another key, or a damaged one, is recomputed, never trusted.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

KEY_FIELDS = ("model", "model_config", "weights", "vocabulary", "prompt")


def cache_dir(table_path: str | Path) -> Path:
    table_path = Path(table_path)
    return table_path.with_name(table_path.name + ".labels")


def cache_path(table_path: str | Path, key: dict) -> Path:
    """The cache file of ``key`` (a dict of :data:`KEY_FIELDS`) for the table at ``table_path``."""
    text = json.dumps({k: key[k] for k in KEY_FIELDS}, sort_keys=True)
    name = hashlib.blake2b(text.encode("utf-8"), digest_size=16).hexdigest()
    return cache_dir(table_path) / f"{name}.npz"


def read(path: Path, key: dict, rows: int) -> np.ndarray | None:
    """The cached (rows × width) float32 matrix of ``key``; None when absent, of another key or damaged."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as f:
            stored = json.loads(str(f["key"]))
            matrix = np.asarray(f["embeddings"], dtype=np.float32)
    except (OSError, ValueError, KeyError):  # truncated or not ours: recompute
        return None
    want = {k: key[k] for k in KEY_FIELDS}
    if stored != want or matrix.ndim != 2 or matrix.shape[0] != rows or not np.isfinite(matrix).all():
        return None
    return matrix


def write(path: Path, key: dict, matrix: np.ndarray) -> None:
    """Store ``matrix`` under ``key`` atomically (ranks of a distributed run may write it at once)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.npz")
    key_text = json.dumps({k: key[k] for k in KEY_FIELDS}, sort_keys=True)
    np.savez(tmp, key=np.array(key_text), embeddings=np.asarray(matrix, dtype=np.float32))
    os.replace(tmp, path)
