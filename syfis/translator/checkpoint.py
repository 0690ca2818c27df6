"""One-file translator checkpoints: model, optimizer, config, vocabulary, step, RNG states, feature info.

Written to a temporary name and renamed, so a partial file is never mistaken for a checkpoint.
"""

from __future__ import annotations

from pathlib import Path

import torch

from syfis.checkpointing import load_checkpoint_file, load_state_checked, save_checkpoint_file, training_state
from syfis.errors import DataError
from syfis.translator.config import TranslatorConfig
from syfis.translator.model import Translator, TranslatorShape
from syfis.translator.tokenizer import Vocab

FORMAT = "syfis-translator"
VERSION = 1


def save_checkpoint(path: str | Path, *, model: Translator, optimizer: torch.optim.Optimizer | None,
                    vocab: Vocab, step: int, features: dict, rng: list[dict] | None = None,
                    extra: dict | None = None) -> Path:
    """``features`` records the visual input: ``{"dim", "file_dim", "path"}``; ``rng`` one state per rank."""
    ckpt = {
        "format": FORMAT,
        "version": VERSION,
        "config": model.config.to_dict(),
        "vocab": list(vocab.tokens),
        "vocab_digest": vocab.digest(),
        "features": dict(features),
        "step": int(step),
        **training_state(model, optimizer, rng, extra),
    }
    return save_checkpoint_file(path, ckpt)


def load_checkpoint(path: str | Path) -> dict:
    """The checkpoint dict, checked to be a translator checkpoint whose vocabulary fits its weights."""
    path = Path(path)
    ckpt = load_checkpoint_file(path, FORMAT, "translator", "train one with `syfis train-translator`")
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


def build_model(ckpt: dict, source: str = "checkpoint") -> tuple[Translator, Vocab]:
    """The translator of a checkpoint dict (weights loaded, shapes checked tensor by tensor)."""
    config = TranslatorConfig.from_dict(ckpt["config"], source=f"{source} config")
    vocab = Vocab(ckpt["vocab"])
    shape = TranslatorShape(vocab_size=len(vocab), feature_dim=int(ckpt["features"]["dim"]))
    model = Translator(config, shape)
    load_state_checked(model, ckpt["model"], source, strict=True)
    return model, vocab


def load_translator(path: str | Path, vocab: Vocab | None = None) -> tuple[Translator, Vocab, dict]:
    """The translator of a checkpoint (eval mode), its vocabulary and the checkpoint dict.

    Pass ``vocab`` to require that the caller's token ids mean the same words as the checkpoint's.
    """
    ckpt = load_checkpoint(path)
    model, ckpt_vocab = build_model(ckpt, str(path))
    if vocab is not None and vocab.digest() != ckpt_vocab.digest():
        raise DataError(path, "vocab", f"the checkpoint's vocabulary ({len(ckpt_vocab)} tokens, digest "
                        f"{ckpt_vocab.digest()}) differs from the one given ({len(vocab)} tokens, digest "
                        f"{vocab.digest()})", "use the vocabulary saved in the checkpoint")
    model.eval()
    return model, ckpt_vocab, ckpt
