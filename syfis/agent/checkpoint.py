"""One-file agent checkpoints, loading PREVALENT / Recurrent-VLN-BERT weights, and the translator.

A checkpoint holds the config, the tokenizer (vocabulary + digest), the feature setup, the translator's
config and vocabulary (its weights are part of the agent's), model + optimizer state, the iteration,
data position and RNG states; it is written to a temporary name and renamed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from syfis.agent.config import AgentConfig
from syfis.agent.model import NavigationAgent
from syfis.agent.tokenizer import AgentTokenizer, tokenizer_from_dict
from syfis.checkpointing import load_checkpoint_file, load_state_checked, save_checkpoint_file, training_state
from syfis.errors import DataError

FORMAT = "syfis-agent"
VERSION = 1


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

    model, vocab, ckpt = load_translator(path)  # weights that do not fit are a DataError naming the tensor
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
    ckpt = {
        "format": FORMAT,
        "version": VERSION,
        "config": model.config.to_dict(),
        "tokenizer": tokenizer.to_dict(),
        "features": dict(features),
        "translator": translator.to_dict() if translator is not None else None,
        "iteration": int(iteration),
        **training_state(model, optimizer, rng, extra),
    }
    return save_checkpoint_file(path, ckpt)


def load_checkpoint(path: str | Path) -> dict:
    return load_checkpoint_file(path, FORMAT, "agent", "train one with `syfis train-agent`")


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
