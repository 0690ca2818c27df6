"""One-file translator checkpoints: model, optimizer, config, vocabulary, step, RNG states, feature info.

Written to a temporary name and renamed, so a partial file is never mistaken for a checkpoint.
"""

from __future__ import annotations

from pathlib import Path

import torch

from syfis.errors import DataError
from syfis.runtime.checkpointing import (
    load_checkpoint_file,
    load_state_checked,
    save_checkpoint_file,
    training_state,
)
from syfis.text.encoder import TextCodec, text_encoder_from_info
from syfis.text.tokenizer import tokenizer_from_dict
from syfis.text.vocab import Vocab
from syfis.translator.config import TranslatorConfig
from syfis.translator.model import Translator, TranslatorShape

FORMAT = "syfis-translator"
VERSION = 1


def save_checkpoint(path: str | Path, *, model: Translator, optimizer: torch.optim.Optimizer | None,
                    vocab, step: int, features: dict, rng: list[dict] | None = None,
                    extra: dict | None = None, text_encoder: dict | None = None) -> Path:
    """``features`` records the visual input: ``{"dim", "file_dim", "path"}``; ``rng`` one state per rank.

    ``vocab``: a :class:`Vocab` (words mode) or a ``TextCodec`` (states mode, with ``text_encoder`` the
    encoder's description from ``load_text_encoder``; its weights are the model's ``text_encoder.*``)."""
    tokens = list(vocab.tokens) if isinstance(vocab, Vocab) else list(vocab.tokenizer.tokens)
    ckpt = {
        "format": FORMAT,
        "version": VERSION,
        "config": model.config.to_dict(),
        "vocab": tokens,
        "vocab_digest": vocab.digest(),
        "text_encoder": text_encoder,
        "features": dict(features),
        "step": int(step),
        **training_state(model, optimizer, rng, extra),
    }
    return save_checkpoint_file(path, ckpt)


def load_checkpoint(path: str | Path) -> dict:
    """The checkpoint dict, checked to be a translator checkpoint whose vocabulary fits its weights."""
    path = Path(path)
    ckpt = load_checkpoint_file(path, FORMAT, "translator", "train one with `syfis train-translator`")
    vocab = checkpoint_vocab(ckpt)
    if vocab.digest() != ckpt["vocab_digest"]:
        raise DataError(path, "vocab", "the stored vocabulary does not match its recorded digest")
    key = "embedding.weight" if "embedding.weight" in ckpt["model"] else "generator.3.weight"
    rows = ckpt["model"][key].shape[0]
    if rows != len(vocab):
        raise DataError(path, key, f"the model has {rows} token rows but the "
                        f"checkpoint's vocabulary has {len(vocab)} tokens",
                        "the checkpoint was assembled from another vocabulary; retrain, or use the "
                        "checkpoint that belongs to these weights")
    return ckpt


def checkpoint_vocab(ckpt: dict):
    """The checkpoint's vocabulary: a :class:`Vocab`, or the text encoder's ``TextCodec``."""
    if ckpt.get("text_encoder"):
        return TextCodec(tokenizer_from_dict(ckpt["text_encoder"]["tokenizer"]))
    return Vocab(ckpt["vocab"])


def build_model(ckpt: dict, source: str = "checkpoint", with_text_encoder: bool = True):
    """The translator of a checkpoint dict (weights loaded, shapes checked tensor by tensor) and its
    vocabulary. A states-mode translator comes with its frozen text encoder unless ``with_text_encoder``
    is False (inside the agent, which gives it its own token states)."""
    config = TranslatorConfig.from_dict(ckpt["config"], source=f"{source} config")
    vocab = checkpoint_vocab(ckpt)
    enc_info = ckpt.get("text_encoder")
    text_dim = int(enc_info["config"]["hidden"]) if enc_info else None
    shape = TranslatorShape(vocab_size=len(ckpt["vocab"]), feature_dim=int(ckpt["features"]["dim"]),
                            text_dim=text_dim)
    model = Translator(config, shape)
    state = ckpt["model"]
    if enc_info:
        if with_text_encoder:
            encoder, tok = text_encoder_from_info(enc_info)
            model.attach_text_encoder(encoder, tok.pad_id, tok.cls_id, tok.sep_id)
        else:
            state = {k: v for k, v in state.items() if not k.startswith("text_encoder.")}
            model.specials = (vocab.pad_id, vocab.bos_id, vocab.eos_id)
    load_state_checked(model, state, source, strict=True)
    if model.text_encoder is not None:
        model.text_encoder.train(False)
    return model, vocab


def load_translator(path: str | Path, vocab=None, with_text_encoder: bool = True):
    """The translator of a checkpoint (eval mode), its vocabulary and the checkpoint dict.

    Pass ``vocab`` to require that the caller's token ids mean the same words as the checkpoint's.
    """
    ckpt = load_checkpoint(path)
    model, ckpt_vocab = build_model(ckpt, str(path), with_text_encoder)
    if vocab is not None and vocab.digest() != ckpt_vocab.digest():
        raise DataError(path, "vocab", f"the checkpoint's vocabulary ({len(ckpt_vocab)} tokens, digest "
                        f"{ckpt_vocab.digest()}) differs from the one given ({len(vocab)} tokens, digest "
                        f"{vocab.digest()})", "use the vocabulary saved in the checkpoint")
    model.eval()
    return model, ckpt_vocab, ckpt
