"""A CLIP model choice's identity (open_clip name, config digest, tag), cached beside the landmark table.

Resolving ``--clip-model``/``--clip-pretrained`` reads open_clip's registry, and importing open_clip
imports torch and torchvision: ~6 s of CPU and ~0.8 GB in the process — in a build whose every view
is in the table already, only to compute the detector id that the table is checked against (and the
build's shard workers, forked from that process, inherit it: 1.3 GB for the largest). The name, the
config digest and the checked tag depend only on the two arguments, the config file a path argument
names and the installed open_clip, so they are kept under ``<table>.labels/`` (beside the label
embeddings, :mod:`.label_cache`) under that key. A checkpoint file's weights id is its sha256,
computed every time: it is the file's content, and hashing it needs no torch.
"""

from __future__ import annotations

import hashlib
import importlib.metadata as md
import json
import os
from pathlib import Path

from syfis.landmarks.label_cache import cache_dir


def key_of(model: str, pretrained: str, open_clip_version: str | None = None) -> dict | None:
    """The cache key of a model argument and ``pretrained`` (``tag:NAME``, ``file`` or ``random``);
    None when the choice is not cached (hub and local-dir models: their config lives outside open_clip)."""
    if model.startswith(("hf-hub:", "local-dir:")):
        return None
    try:
        version = open_clip_version or md.version("open_clip_torch")
    except md.PackageNotFoundError:
        return None  # the full resolve says open_clip is missing
    key = {"model": model, "pretrained": pretrained, "open_clip": version, "model_file": None}
    if Path(model).suffix == ".json":
        try:
            key["model_file"] = hashlib.sha256(Path(model).read_bytes()).hexdigest()
        except OSError:
            return None  # the full resolve says what is wrong with the file
    return key


def path_of(table_path: str | Path, key: dict) -> Path:
    name = hashlib.blake2b(json.dumps(key, sort_keys=True).encode(), digest_size=16).hexdigest()
    return cache_dir(table_path) / f"spec-{name}.json"


def read(table_path: str | Path, key: dict) -> dict | None:
    """The cached ``{"name", "config_digest", "weights_id"}`` of ``key``; None when absent or damaged."""
    try:
        stored = json.loads(path_of(table_path, key).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(stored, dict) or stored.get("key") != key:
        return None
    value = stored.get("spec")
    fields = ("name", "config_digest", "weights_id")
    return value if isinstance(value, dict) and all(isinstance(value.get(f), str) for f in fields) else None


def write(table_path: str | Path, key: dict, spec: dict) -> None:
    """Store ``spec`` under ``key`` atomically (ranks of a distributed run may write it at once)."""
    path = path_of(table_path, key)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps({"key": key, "spec": spec}, sort_keys=True), encoding="utf-8")
    os.replace(tmp, path)
