"""One-file agent checkpoints, loading PREVALENT / Recurrent-VLN-BERT weights, and the translator.

A checkpoint holds the config, the tokenizer (vocabulary + digest), the feature setup, the translator's
config and vocabulary (its weights are part of the agent's), model + optimizer state, the iteration,
data position and RNG states; it is written to a temporary name and renamed.
"""

from __future__ import annotations

import os
import random
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from syfis.agent.config import AgentConfig
from syfis.agent.model import NavigationAgent
from syfis.agent.tokenizer import AgentTokenizer, tokenizer_from_dict
from syfis.errors import DataError

FORMAT = "syfis-agent"
VERSION = 1


def rng_state() -> dict:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


@dataclass
class TranslatorInfo:
    """What the agent needs to rebuild its translator: config, vocabulary, and where it came from."""

    config: dict
    vocab: list[str]
    feature_dim: int
    source: str

    def build(self):
        from syfis.translator.config import TranslatorConfig
        from syfis.translator.model import Translator, TranslatorShape

        cfg = TranslatorConfig.from_dict(self.config, source=f"translator config of {self.source}")
        return Translator(cfg, TranslatorShape(vocab_size=len(self.vocab), feature_dim=self.feature_dim))

    def to_dict(self) -> dict:
        return {
            "config": self.config,
            "vocab": self.vocab,
            "feature_dim": self.feature_dim,
            "source": self.source,
        }


def load_pretrained_translator(path: str | Path) -> tuple[torch.nn.Module, TranslatorInfo]:
    """The pre-trained translator of a ``syfis train-translator`` checkpoint, with its weights loaded."""
    from syfis.translator.checkpoint import load_translator

    try:
        model, vocab, ckpt = load_translator(path)
    except RuntimeError as e:  # load_state_dict: the checkpoint predates / postdates the translator code
        raise DataError(path, "model", f"the translator checkpoint does not fit the translator model: "
                        f"{str(e).splitlines()[-1].strip()}",
                        "re-train it with this version of `syfis train-translator`") from None
    model.train()
    info = TranslatorInfo(dict(ckpt["config"]), list(vocab.tokens), int(ckpt["features"]["dim"]), str(path))
    return model, info


def save_checkpoint(
    path: str | Path,
    *,
    model: NavigationAgent,
    optimizer: torch.optim.Optimizer | None,
    tokenizer: AgentTokenizer,
    iteration: int,
    features: dict,
    translator: TranslatorInfo | None,
    rng: list[dict] | None = None,
    extra: dict | None = None,
) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ckpt = {
        "format": FORMAT,
        "version": VERSION,
        "config": model.config.to_dict(),
        "tokenizer": tokenizer.to_dict(),
        "features": dict(features),
        "translator": translator.to_dict() if translator is not None else None,
        "iteration": int(iteration),
        "model": model.state_dict(),
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "rng": rng if rng is not None else [rng_state()],
        "extra": extra or {},
    }
    tmp = path.with_name(path.name + ".tmp")
    torch.save(ckpt, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "", "checkpoint not found")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:  # torch raises many types for a damaged file
        raise DataError(path, "", f"cannot read checkpoint: {e}") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise DataError(path, "", "not a syfis agent checkpoint", "train one with `syfis train-agent`")
    return ckpt


def build_agent(
    ckpt: dict, source: str = "checkpoint"
) -> tuple[NavigationAgent, AgentTokenizer, TranslatorInfo | None]:
    """The agent of a checkpoint dict (weights loaded, shapes checked tensor by tensor)."""
    config = AgentConfig.from_dict(ckpt["config"], source=f"{source} config")
    tokenizer = tokenizer_from_dict(ckpt["tokenizer"])
    info = TranslatorInfo(**ckpt["translator"]) if ckpt.get("translator") else None
    translator = info.build() if info is not None else None
    model = NavigationAgent(
        config, len(tokenizer), int(ckpt["features"]["dim"]) + config.angle_dim, translator
    )
    load_state_checked(model, ckpt["model"], source, strict=True)
    return model, tokenizer, info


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
        raise DataError(source, "", f"checkpoint tensors do not match the model: {what}")
    model.load_state_dict(state, strict=False)
    return missing, unexpected


def _unwrap_state_dict(obj: object, path: Path) -> dict:
    """Plain ``pytorch_model.bin`` or Recurrent-VLN-BERT snapshots (``{"vln_bert": {"state_dict": ...}}``)."""
    if isinstance(obj, dict) and "vln_bert" in obj and isinstance(obj["vln_bert"], dict):
        obj = obj["vln_bert"].get("state_dict", obj["vln_bert"])
    if isinstance(obj, dict) and "state_dict" in obj and isinstance(obj["state_dict"], dict):
        obj = obj["state_dict"]
    if not isinstance(obj, dict) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise DataError(path, "", "not a state dict of tensors", "pass PREVALENT's pytorch_model.bin")
    return obj


def map_pretrained_keys(state: dict) -> dict:
    """PREVALENT names the backbone ``bert.*`` (or nothing); the agent calls it ``vln_bert.*``."""
    out = {}
    for key, value in state.items():
        if key.startswith("module."):
            key = key[len("module.") :]
        if key.startswith("bert."):
            key = "vln_bert." + key[len("bert.") :]
        elif key.split(".")[0] in ("embeddings", "lalayer", "addlayer", "vision_encoder", "pooler"):
            key = "vln_bert." + key
        out[key] = value
    return out


def load_pretrained_weights(
    model: NavigationAgent, path: str | Path, tokenizer: AgentTokenizer
) -> tuple[list[str], list[str]]:
    """Initialise from PREVALENT / Recurrent-VLN-BERT weights. Returns (fresh keys, ignored keys).

    Their word embeddings must have one row per token of ``tokenizer`` (the BERT vocab.txt).
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "", "pretrained weights not found")
    try:
        raw = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:
        raise DataError(path, "", f"cannot read weights: {e}") from None
    state = map_pretrained_keys(_unwrap_state_dict(raw, path))
    emb = state.get("vln_bert.embeddings.word_embeddings.weight")
    if emb is not None and emb.shape[0] != len(tokenizer):
        raise DataError(
            path,
            "vln_bert.embeddings.word_embeddings.weight",
            f"the weights have {emb.shape[0]} token embeddings but the vocabulary has "
            f"{len(tokenizer)} tokens",
            "use the vocab.txt that belongs to these weights",
        )
    state = {k: v for k, v in state.items() if not k.startswith("translator.")}
    fresh, ignored = load_state_checked(model, state, str(path), strict=False)
    return fresh, ignored
