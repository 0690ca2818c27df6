"""Loading an open_clip model by name + pretrained tag or local checkpoint, with clear errors.

``model`` is a registered open_clip architecture (``open_clip.list_models()``), an ``hf-hub:`` /
``local-dir:`` name, or the path of an architecture JSON (``{embed_dim, vision_cfg, text_cfg}``), which is
registered under its file stem. ``pretrained`` is a tag of that model (``openai``), the path of a
checkpoint file, or None / ``none`` for random weights (seeded, for benchmarks).
"""

from __future__ import annotations

import difflib
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from syfis.errors import DataError, SyfisError
from syfis.hashing import sha256_file

RANDOM_WEIGHTS = "none"


@dataclass(frozen=True)
class ClipSpec:
    """A resolved model choice: open_clip name, weights, and their identities for the detector id."""

    name: str
    pretrained: str | None  # tag, checkpoint path, or None (random weights)
    config_digest: str
    weights_id: str

    @property
    def is_file(self) -> bool:
        return self.pretrained is not None and Path(self.pretrained).is_file()


def _sha256(path: Path) -> str:
    return "sha256:" + sha256_file(path)


def _looks_like_path(value: str) -> bool:
    return "/" in value or "\\" in value or Path(value).suffix in (".pt", ".pth", ".bin", ".safetensors",
                                                                     ".ckpt", ".npz")


def resolve_model_name(model: str) -> str:
    """The open_clip architecture name for ``model``, registering a config JSON path if given."""
    import open_clip

    if model.startswith(("hf-hub:", "local-dir:")):
        return model
    path = Path(model)
    if path.suffix == ".json":
        if not path.is_file():
            raise DataError(path, "", "model config file not found")
        try:
            cfg = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as e:
            raise DataError(path, "", f"cannot read the model config: {e}") from None
        if not (isinstance(cfg, dict) and all(k in cfg for k in ("embed_dim", "vision_cfg", "text_cfg"))):
            raise DataError(path, "", "an open_clip model config needs 'embed_dim', 'vision_cfg' and "
                            "'text_cfg'", "copy the layout of open_clip/model_configs/ViT-B-32.json")
        open_clip.add_model_config(path)
        return path.stem
    known = open_clip.list_models()
    cleaned = model.replace("/", "-")
    if cleaned not in known:
        close = difflib.get_close_matches(cleaned, known, n=5, cutoff=0.5)
        hint = f"close ones: {', '.join(close)}" if close else "see `open_clip.list_models()`"
        raise SyfisError(f"unknown open_clip model {model!r} ({hint}; or pass the path of a model "
                         f"config .json)")
    return cleaned


def resolve(model: str, pretrained: str | None) -> ClipSpec:
    """Check the model name and weights without loading anything heavy."""
    import open_clip

    name = resolve_model_name(model)
    cfg = open_clip.get_model_config(name) if not name.startswith("hf-hub:") else {"hf": name}
    config_digest = "blake2b:" + hashlib.blake2b(
        json.dumps(cfg, sort_keys=True).encode(), digest_size=16).hexdigest()
    if name.startswith(("hf-hub:", "local-dir:")):
        return ClipSpec(name, None, config_digest, name)
    if pretrained is None or pretrained.strip().lower() in ("", RANDOM_WEIGHTS, "random"):
        return ClipSpec(name, None, config_digest, "random(seed=0)")
    path = Path(pretrained)
    if path.exists() or _looks_like_path(pretrained):
        if not path.is_file():
            raise DataError(path, "", "checkpoint file not found",
                            "--clip-pretrained takes a tag of the model (e.g. openai) or a checkpoint file")
        try:
            weights_id = _sha256(path)
        except OSError as e:
            raise DataError(path, "", f"cannot read the checkpoint: {e}") from None
        return ClipSpec(name, str(path), config_digest, weights_id)
    tags = open_clip.list_pretrained_tags_by_model(name)
    if pretrained not in tags:
        close = difflib.get_close_matches(pretrained, tags, n=5, cutoff=0.4) or tags
        raise SyfisError(f"{pretrained!r} is neither a pretrained tag of {name} nor a checkpoint file "
                         f"(tags of {name}: {', '.join(close) or 'none'})")
    return ClipSpec(name, pretrained, config_digest, pretrained)


def load(spec: ClipSpec, device: str):
    """(model in eval mode, image preprocess, tokenizer)."""
    import open_clip
    import torch

    if spec.pretrained is None:
        torch.manual_seed(0)  # random weights are only meaningful when reproducible
    try:
        model, _, preprocess = open_clip.create_model_and_transforms(
            spec.name, pretrained=spec.pretrained, device=device)
    except Exception as e:  # open_clip raises RuntimeError/KeyError/pickle errors for bad weights
        if spec.is_file:
            raise DataError(spec.pretrained, "", f"cannot load this checkpoint into {spec.name}: "
                            f"{type(e).__name__}: {str(e)[:300]}",
                            "is it an open_clip state dict of the same architecture?") from None
        raise SyfisError(f"cannot load open_clip {spec.name} with weights {spec.pretrained!r}: "
                         f"{type(e).__name__}: {str(e)[:300]} (without network access, pass a local "
                         f"checkpoint file to --clip-pretrained)") from None
    model.eval()
    tokenizer = open_clip.get_tokenizer(spec.name)
    return model, preprocess, tokenizer
