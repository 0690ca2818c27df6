"""Pre-train the translator on SyFiS shards: L = α1·SIG + α2·DSL, AdamW (paper §3.3).

Reads top to bottom: data -> model -> optimizer -> (resume) -> loop [batch, loss, step, log, eval, save].
Every step of every trajectory is an example. Batches come from a seeded per-epoch permutation indexed
by the global step, so resuming from a checkpoint replays exactly the batches an uninterrupted run sees.

Distributed data parallel (one process per rank, gloo on CPU)::

    torchrun --nproc_per_node 2 -m syfis.cli.app train-translator --data OUT --features F.h5 --out RUN
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch

from syfis.errors import DataError, SyfisError
from syfis.features.stores import open_features
from syfis.runtime.checkpointing import load_state_checked, set_rng_state
from syfis.runtime.determinism import stable_seed
from syfis.runtime.devices import resolve_device
from syfis.runtime.distributed import barrier, gather_rng_states, init_distributed
from syfis.runtime.interrupts import StopOnSignal, resume_command
from syfis.runtime.progress import JobProgress
from syfis.runtime.tracking import Tracker
from syfis.text.encoder import (
    TextCodec,
    load_text_encoder,
    text_encoder_from_info,
    unknown_rate,
)
from syfis.text.vocab import Vocab
from syfis.translator.checkpoint import checkpoint_vocab, load_checkpoint, save_checkpoint
from syfis.translator.config import TranslatorConfig
from syfis.translator.data import (
    SkipReport,
    TranslatorDataset,
    build_examples,
    collate_for,
    read_rows,
    source_instructions,
    texts_of,
)
from syfis.translator.data import make_loader as _batches
from syfis.translator.evaluate import evaluate_dataset
from syfis.translator.model import Translator, TranslatorShape
from syfis.translator.objective import losses, run_batch

CHECKPOINT_NAME = "checkpoint.pt"
LOG_NAME = "log.jsonl"
CURVE_NAME = "curve.png"


class StepBatches:
    """Batch ``s`` of rank ``r`` is a pure function of (seed, s, r): an infinite, resumable batch sampler."""

    def __init__(self, n: int, batch_size: int, seed: int, rank: int = 0, world: int = 1,
                 start_step: int = 0) -> None:
        if n < world:
            raise SyfisError(f"only {n} training examples for {world} ranks")
        self.n, self.seed, self.rank, self.world, self.start_step = n, seed, rank, world, start_step
        self.per_rank = n // world
        self.batch_size = min(batch_size, self.per_rank)
        self.steps_per_epoch = self.per_rank // self.batch_size
        self._epoch = -1
        self._order: np.ndarray | None = None

    def batch_at(self, step: int) -> list[int]:
        epoch, j = divmod(step, self.steps_per_epoch)
        if epoch != self._epoch:
            rng = np.random.default_rng(stable_seed("translator-batches", self.seed, epoch))
            perm = rng.permutation(self.n)
            self._order = perm[self.rank :: self.world][: self.per_rank]
            self._epoch = epoch
        return self._order[j * self.batch_size : (j + 1) * self.batch_size].tolist()

    def __iter__(self):
        step = self.start_step
        while True:
            yield self.batch_at(step)
            step += 1


class _Log:
    def __init__(self, path: Path | None) -> None:
        self.path = path

    def write(self, record: dict) -> None:
        if self.path is None:
            return
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(record) + "\n")


def _load_split(data_dir: Path, split: str, vocab, features, max_len: int):
    """``split`` may join several with commas ("train,aug"): their rows are concatenated in that order."""
    rows = [row for name in split.split(",") for row in read_rows(data_dir, name.strip())]
    if vocab is None:
        vocab = Vocab.build(texts_of(rows))
    examples, report = build_examples(rows, vocab, features, max_len)
    return vocab, examples, report


def _print_report(console, split: str, report: SkipReport) -> None:
    if console is None:
        return
    console.print(f"[bold]{split}[/]: {report.kept} steps")
    for line in report.lines():
        console.print(f"  [yellow]{line}[/]")


def train(data_dir: str | Path, features_path: str | Path, out_dir: str | Path, *,
          config: TranslatorConfig, split: str = "train", val_splits: tuple[str, ...] = (),
          resume: str | Path | None = None, steps: int | None = None, console=None,
          device: str = "auto", curve: bool = True, text_encoder: str | Path | None = None,
          vocab_txt: str | Path | None = None, wandb: bool = False) -> Path:
    """Train (or resume) and return the path of the final checkpoint ``OUT/checkpoint.pt``.

    ``text_encoder``: an agent checkpoint or PREVALENT ``pytorch_model.bin`` (+ ``vocab_txt``) whose
    frozen language branch encodes every text; the translator's LSTM reads those token states, as it
    reads the agent's X inside the agent (``syfis.text.encoder``). ``wandb``: also log to Weights & Biases
    (``syfis.runtime.tracking``; TensorBoard event files are always written)."""
    data_dir, out_dir = Path(data_dir), Path(out_dir)
    torch_device = resolve_device(device)
    dist_info = init_distributed(torch_device.type)
    console = console if dist_info.main else None

    # --- resume: the checkpoint's config, vocabulary and feature slice win --------------------------------
    ckpt = None
    vocab = None
    encoder, enc_info = None, None
    if resume is not None:
        ckpt = load_checkpoint(resume)
        config = TranslatorConfig.from_dict(ckpt["config"], source=f"{resume} config")
        vocab = checkpoint_vocab(ckpt)
        enc_info = ckpt.get("text_encoder")
        if enc_info:
            encoder, _ = text_encoder_from_info(enc_info)  # weights: the checkpoint's text_encoder.*
    elif text_encoder is not None:
        encoder, tokenizer, enc_info = load_text_encoder(text_encoder, vocab_txt)
        vocab = TextCodec(tokenizer)
    if steps is not None:
        config = config.override(steps=steps)

    # --- data -------------------------------------------------------------------------------------------
    features = open_features(features_path, dim=config.feature_dim)
    if ckpt is not None and features.dim != ckpt["features"]["dim"]:
        raise DataError(features_path, "", f"features have {features.dim} dimensions, the checkpoint "
                        f"{resume} was trained on {ckpt['features']['dim']}",
                        "resume with the same --features")
    built_vocab, examples, report = _load_split(data_dir, split, vocab if encoder is not None else None,
                                                features, config.max_len)
    if vocab is not None and built_vocab.digest() != vocab.digest():
        raise DataError(resume, "vocab", f"the checkpoint's vocabulary ({len(vocab)} tokens, digest "
                        f"{vocab.digest()}) is not the one split {split!r} of {data_dir} builds "
                        f"({len(built_vocab)} tokens, digest {built_vocab.digest()})",
                        "resume on the dataset the checkpoint was trained on, or start a fresh run")
    vocab = built_vocab
    _print_report(console, split, report)
    if not examples:
        raise DataError(data_dir, split, "no training examples left", "check that --features covers the "
                        "dataset's viewpoints")
    train_set = TranslatorDataset(examples, features)
    val_sets: dict[str, TranslatorDataset] = {}
    for vs in val_splits:
        _, val_examples, val_report = _load_split(data_dir, vs, vocab, features, config.max_len)
        _print_report(console, vs, val_report)
        if val_examples:
            val_sets[vs] = TranslatorDataset(val_examples, features)

    # --- model and optimizer ----------------------------------------------------------------------------
    torch.manual_seed(config.seed)
    shape = TranslatorShape(vocab_size=len(vocab), feature_dim=features.dim,
                            text_dim=encoder.hidden if encoder is not None else None)
    model = Translator(config, shape)
    if encoder is not None:
        model.attach_text_encoder(encoder, vocab.pad_id, vocab.bos_id, vocab.eos_id)
    model.to(torch_device)
    batch_collate = collate_for(vocab, close_text=encoder is not None, dsl_fallback=config.dsl_fallback)
    # the frozen text encoder is not optimised
    optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=config.lr,
                                  weight_decay=config.weight_decay)
    step = 0
    if ckpt is not None:
        load_state_checked(model, ckpt["model"], str(resume), strict=True)
        optimizer.load_state_dict(ckpt["optimizer"])
        step = int(ckpt["step"])
        states = ckpt["rng"]
        set_rng_state(states[dist_info.rank] if dist_info.rank < len(states) else states[0])
    else:
        torch.manual_seed(stable_seed("translator-dropout", config.seed, dist_info.rank))
    net = model
    if dist_info.world > 1:
        from torch.nn.parallel import DistributedDataParallel

        net = DistributedDataParallel(model, find_unused_parameters=True)
    feature_info = {"dim": features.dim, "file_dim": features.file_dim,
                    "path": str(Path(features_path).resolve())}

    out_dir.mkdir(parents=True, exist_ok=True)
    log = _Log(out_dir / LOG_NAME if dist_info.main else None)
    if dist_info.main and ckpt is None:
        (out_dir / LOG_NAME).unlink(missing_ok=True)
        (out_dir / "config.json").write_text(json.dumps(config.to_dict(), indent=2) + "\n")
    ckpt_path = out_dir / CHECKPOINT_NAME

    def save(at_step: int) -> None:
        states = gather_rng_states(dist_info)
        if dist_info.main:
            save_checkpoint(ckpt_path, model=model, optimizer=optimizer, vocab=vocab, step=at_step,
                            features=feature_info, rng=states, text_encoder=enc_info,
                            extra={"data": str(data_dir), "split": split, "skipped": report.to_dict()})

    def run_eval(at_step: int) -> None:
        if not dist_info.main or not val_sets:
            return
        for name, ds in val_sets.items():
            metrics = evaluate_dataset(model, ds, config.batch_size, config.eval_max_examples,
                                       collate_fn=batch_collate)
            log.write({"step": at_step, "eval": name, **metrics})
            tracker.log(f"eval/{name}", at_step, metrics)
            tracker.flush()
            if console is not None:
                console.print(f"  step {at_step} {name}: token acc {metrics['sig_token_accuracy']:.3f} "
                              f"ppl {metrics['sig_perplexity']:.2f} "
                              f"DSL rank {metrics['dsl_ranking_accuracy']:.3f} "
                              f"landmark {metrics['landmark_accuracy']:.3f}", highlight=False)

    # --- loop -------------------------------------------------------------------------------------------
    sampler = StepBatches(len(train_set), config.batch_size, config.seed, dist_info.rank, dist_info.world,
                          start_step=step)
    loader = iter(_batches(train_set, sampler, config.num_workers, config.seed, batch_collate))
    data_record = data_summary(data_dir, vocab, report, config.dsl_fallback)
    log.write({"data": data_record})
    if console is not None:
        console.print(data_line(data_record), highlight=False)
    tracker = Tracker(out_dir, enabled=dist_info.main, wandb=wandb, config=config.to_dict(), start_step=step,
                      job="train-translator")
    progress = JobProgress("train-translator", config.steps, completed=step, unit="steps",
                           console=console, enabled=console is not None)
    window = {"loss": 0.0, "sig": 0.0, "dsl": 0.0, "n": 0, "data_s": 0.0, "step_s": 0.0}
    model.train()
    with StopOnSignal() as stop, progress:
        while step < config.steps:
            t0 = time.perf_counter()
            batch = next(loader)
            t1 = time.perf_counter()
            batch = {k: v.to(torch_device) if torch.is_tensor(v) else v for k, v in batch.items()}
            out = run_batch(net, batch)
            loss, sig, dsl = losses(out, batch, config.alpha_sig, config.alpha_dsl, config.margin)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if config.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
            optimizer.step()
            step += 1
            t2 = time.perf_counter()
            for key, value in (("loss", loss), ("sig", sig), ("dsl", dsl)):
                window[key] += float(value.detach())
            window["n"] += 1
            window["data_s"] += t1 - t0
            window["step_s"] += t2 - t0
            if step % config.log_every == 0 or step == config.steps:
                n = window["n"]
                record = {"step": step, "loss": window["loss"] / n, "sig": window["sig"] / n,
                          "dsl": window["dsl"] / n, "lr": optimizer.param_groups[0]["lr"],
                          "step_s": window["step_s"] / n, "data_s": window["data_s"] / n}
                log.write(record)
                tracker.log("train", step, {k: v for k, v in record.items() if k != "step"}, rate="steps")
                progress.update(step, info=f"loss {record['loss']:.3f} sig {record['sig']:.3f} "
                                f"dsl {record['dsl']:.3f}")
                window = dict.fromkeys(window, 0.0)
                window["n"] = 0
            progress.update(step)
            if step < config.steps and stop.requested(dist_info.world):
                save(step)  # Ctrl-C or pre-emption: keep every step done so far
                raise stop.interrupted(f"{ckpt_path} (step {step} of {config.steps})", resume_command())
            if config.eval_every and step % config.eval_every == 0 and step < config.steps:
                run_eval(step)
            if config.checkpoint_every and step % config.checkpoint_every == 0 and step < config.steps:
                save(step)
    save(step)
    run_eval(step)
    tracker.close()
    if dist_info.main and curve:
        from syfis.translator.plot import plot_curves

        plot_curves({"translator": out_dir / LOG_NAME}, out_dir / CURVE_NAME)
    barrier(dist_info)
    return ckpt_path


def data_summary(data_dir: Path, vocab, report: SkipReport, dsl_fallback: bool) -> dict:
    """What the log says about the data: steps for SIG and for DSL (fallback rows are SIG-only unless
    ``dsl_fallback``), and the share of R2R val_unseen instruction words the vocabulary cannot spell."""
    out = {"sig_steps": report.kept, "fallback_steps": report.fallback,
           "dsl_steps": report.kept - (0 if dsl_fallback else report.fallback),
           "text_input": "states" if isinstance(vocab, TextCodec) else "words"}
    found = source_instructions(data_dir)
    if found is not None:
        unknown, total = unknown_rate(vocab, found[1])
        out |= {"instructions": str(found[0]), "instruction_words": total,
                "unknown_rate": unknown / max(total, 1)}
    return out


def data_line(record: dict) -> str:
    line = (f"SIG on {record['sig_steps']} steps, DSL on {record['dsl_steps']} "
            f"({record['fallback_steps']} fallback steps)")
    if "unknown_rate" in record:
        line += (f"; {100 * record['unknown_rate']:.2f} % of the {record['instruction_words']} words of "
                 f"{record['instructions']} are unknown to the translator")
    return line
