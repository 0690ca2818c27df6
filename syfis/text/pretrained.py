"""The weight files a BERT language branch comes from: PREVALENT / Recurrent-VLN-BERT (their state dicts
unwrapped, their key names mapped onto the names syfis uses: ``vln_bert.embeddings.*``,
``vln_bert.lalayer.{i}.*``, ...) or a ``syfis train-agent`` checkpoint.

Read by the agent (``syfis.agent.checkpoint.load_pretrained_weights``) and by the frozen text encoder
(``syfis.text.encoder.load_text_encoder``).
"""

from __future__ import annotations

from pathlib import Path

import torch

from syfis.errors import DataError

# what to pass where weights are expected (--pretrained, --text-encoder)
PRETRAINED_HINT = ("pass PREVALENT's pytorch_model.bin (or its .safetensors) or a `syfis train-agent` "
                   "checkpoint")

# The format tag of `syfis train-agent` checkpoints (syfis.agent.checkpoint writes it). Its home is here,
# below the agent, because the frozen text encoder reads an agent checkpoint's language branch too.
AGENT_FORMAT = "syfis-agent"


def is_agent_checkpoint(raw: object) -> bool:
    return isinstance(raw, dict) and raw.get("format") == AGENT_FORMAT


def unwrap_state_dict(obj: object, path: Path) -> dict:
    """Plain ``pytorch_model.bin`` or Recurrent-VLN-BERT snapshots (``{"vln_bert": {"state_dict": ...}}``)."""
    if isinstance(obj, dict) and "vln_bert" in obj and isinstance(obj["vln_bert"], dict):
        obj = obj["vln_bert"].get("state_dict", obj["vln_bert"])
    if isinstance(obj, dict) and "state_dict" in obj and isinstance(obj["state_dict"], dict):
        obj = obj["state_dict"]
    if not isinstance(obj, dict) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise DataError(path, "", "not a state dict of tensors", PRETRAINED_HINT)
    return obj


def map_pretrained_keys(state: dict) -> dict:
    """PREVALENT names the backbone ``bert.*`` (or nothing); the agent calls it ``vln_bert.*``.
    TF-converted checkpoints call a LayerNorm's weight / bias ``gamma`` / ``beta``."""
    out = {}
    for key, value in state.items():
        if key.startswith("module."):
            key = key[len("module.") :]
        if key.endswith(".gamma"):
            key = key[: -len("gamma")] + "weight"
        elif key.endswith(".beta"):
            key = key[: -len("beta")] + "bias"
        if key.startswith("bert."):
            key = "vln_bert." + key[len("bert.") :]
        elif key.split(".")[0] in ("embeddings", "lalayer", "addlayer", "vision_encoder", "pooler"):
            key = "vln_bert." + key
        out[key] = value
    return out
