"""One-file translator checkpoints: model, optimizer, config, vocabulary, step, RNG states, feature info.

Written to a temporary name and renamed, so a partial file is never mistaken for a checkpoint.
"""

from __future__ import annotations

import os
import random
from pathlib import Path

import numpy as np
import torch

from syfis.errors import DataError
from syfis.translator.config import TranslatorConfig
from syfis.translator.model import Translator, TranslatorShape
from syfis.translator.tokenizer import Vocab

FORMAT = "syfis-translator"
VERSION = 1


def rng_state() -> dict:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


def save_checkpoint(path: str | Path, *, model: Translator, optimizer: torch.optim.Optimizer | None,
                    vocab: Vocab, step: int, features: dict, rng: list[dict] | None = None,
                    extra: dict | None = None) -> Path:
    """``features`` records the visual input: ``{"dim", "file_dim", "path"}``; ``rng`` one state per rank."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ckpt = {
        "format": FORMAT,
        "version": VERSION,
        "config": model.config.to_dict(),
        "vocab": list(vocab.tokens),
        "vocab_digest": vocab.digest(),
        "features": dict(features),
        "step": int(step),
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
    """The checkpoint dict, checked to be a translator checkpoint whose vocabulary fits its weights."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "", "checkpoint not found")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:  # torch raises many types for a damaged file
        raise DataError(path, "", f"cannot read checkpoint: {e}") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise DataError(path, "", "not a syfis translator checkpoint",
                        "train one with `syfis train-translator`")
    vocab = Vocab(ckpt["vocab"])
    if vocab.digest() != ckpt["vocab_digest"]:
        raise DataError(path, "vocab", "the stored vocabulary does not match its recorded digest")
    rows = ckpt["model"]["embedding.weight"].shape[0]
    if rows != len(vocab):
        raise DataError(path, "embedding.weight", f"the model has {rows} token embeddings but the "
                        f"checkpoint's vocabulary has {len(vocab)} tokens",
                        "the checkpoint was assembled from another vocabulary; retrain, or use the "
                        "checkpoint that belongs to these weights")
    return ckpt


def build_model(ckpt: dict) -> tuple[Translator, Vocab]:
    config = TranslatorConfig.from_dict(ckpt["config"], source="checkpoint config")
    vocab = Vocab(ckpt["vocab"])
    shape = TranslatorShape(vocab_size=len(vocab), feature_dim=int(ckpt["features"]["dim"]))
    model = Translator(config, shape)
    model.load_state_dict(ckpt["model"])
    return model, vocab


def load_translator(path: str | Path, vocab: Vocab | None = None) -> tuple[Translator, Vocab, dict]:
    """The translator of a checkpoint (eval mode), its vocabulary and the checkpoint dict.

    Pass ``vocab`` to require that the caller's token ids mean the same words as the checkpoint's.
    """
    ckpt = load_checkpoint(path)
    model, ckpt_vocab = build_model(ckpt)
    if vocab is not None and vocab.digest() != ckpt_vocab.digest():
        raise DataError(path, "vocab", f"the checkpoint's vocabulary ({len(ckpt_vocab)} tokens, digest "
                        f"{ckpt_vocab.digest()}) differs from the one given ({len(vocab)} tokens, digest "
                        f"{vocab.digest()})", "use the vocabulary saved in the checkpoint")
    model.eval()
    return model, ckpt_vocab, ckpt
