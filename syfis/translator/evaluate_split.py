"""Evaluate a checkpoint on a split of a SyFiS dataset, checking that features and vocabulary fit it."""

from __future__ import annotations

from pathlib import Path

from syfis.errors import DataError
from syfis.features.stores import open_features
from syfis.text.encoder import unknown_rate
from syfis.translator.checkpoint import build_model, load_checkpoint
from syfis.translator.data import (
    SkipReport,
    TranslatorDataset,
    build_examples,
    collate_for,
    read_rows,
    source_instructions,
)
from syfis.translator.evaluate import evaluate_dataset
from syfis.world.episodes import read_episodes


def open_checkpoint_features(ckpt: dict, ckpt_path: str | Path, features: str | Path | None):
    """The feature store a checkpoint expects: same slice, and a file of the same width (or the original)."""
    info = ckpt["features"]
    path = Path(features) if features is not None else Path(info["path"])
    store = open_features(path)
    if store.file_dim not in (info["dim"], info["file_dim"]):
        raise DataError(path, "", f"features have {store.file_dim} dimensions, but checkpoint {ckpt_path} "
                        f"was trained on {info['dim']} (from a {info['file_dim']}-dimensional file)",
                        "pass the --features the translator was trained with")
    return open_features(path, dim=info["dim"])


def evaluate_checkpoint(ckpt_path: str | Path, data_dir: str | Path, split: str,
                        features: str | Path | None = None, max_examples: int = 0,
                        batch_size: int = 64, instructions: str | Path | None = None
                        ) -> tuple[dict, SkipReport]:
    """Metrics of a checkpoint on ``split``, and the share of instruction words its vocabulary cannot
    spell (``unknown_rate``) over ``instructions`` (an R2R file; default: the val_unseen file of the
    data dir the SyFiS dataset was built from, when known)."""
    ckpt = load_checkpoint(ckpt_path)
    model, vocab = build_model(ckpt, str(ckpt_path))
    store = open_checkpoint_features(ckpt, ckpt_path, features)
    rows = read_rows(data_dir, split)
    examples, report = build_examples(rows, vocab, store, model.config.max_len)
    if not examples:
        raise DataError(data_dir, split, "no steps to evaluate", "check that --features covers the split")
    metrics = evaluate_dataset(model, TranslatorDataset(examples, store), batch_size, max_examples,
                               collate_fn=collate_for(vocab, model.reads_states, model.config.dsl_fallback))
    metrics["step"] = int(ckpt["step"])
    metrics["text_input"] = "states" if model.reads_states else "words"
    found = source_instructions(data_dir) if instructions is None else (
        Path(instructions), [t for ep in read_episodes(instructions) for t in ep.instructions])
    if found is not None:
        unknown, total = unknown_rate(vocab, found[1])
        metrics["instructions"] = str(found[0])
        metrics["instruction_words"] = total
        metrics["unknown_rate"] = unknown / max(total, 1)
    metrics["blind_vision"] = bool(model.config.blind_vision)
    return metrics, report
