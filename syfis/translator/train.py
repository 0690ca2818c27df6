"""Pre-train the translator on SyFiS shards: L = α1·SIG + α2·DSL, AdamW (paper §3.3).

Reads top to bottom: ``starting_point`` (resume or a text encoder), ``start_run`` (data -> model ->
optimizer -> resumed state -> run folder), then ``train_step``, ``log_train``, ``evaluate_run``, ``save``,
and ``train``, the loop that calls them.
Every step of every trajectory is an example. Batches come from a seeded per-epoch permutation indexed
by the global step, so resuming from a checkpoint replays exactly the batches an uninterrupted run sees.

Distributed data parallel (one process per rank, gloo on CPU)::

    torchrun --nproc_per_node 2 -m syfis.cli.app train-translator --data OUT --features F.h5 --out RUN
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from syfis.errors import DataError, SyfisError
from syfis.features.stores import FeatureStore, open_features
from syfis.runtime.checkpointing import load_state_checked, set_rng_state
from syfis.runtime.determinism import stable_seed
from syfis.runtime.devices import resolve_device
from syfis.runtime.distributed import Dist, barrier, gather_rng_states, init_distributed
from syfis.runtime.interrupts import StopOnSignal, resume_command
from syfis.runtime.progress import JobProgress
from syfis.runtime.tracking import Tracker
from syfis.text.encoder import (
    TextCodec,
    TextEncoder,
    load_text_encoder,
    text_encoder_from_info,
    unknown_rate,
)
from syfis.text.vocab import Vocab
from syfis.translator.checkpoint import checkpoint_vocab, load_checkpoint, save_checkpoint
from syfis.translator.config import TranslatorConfig
from syfis.translator.data import (
    Collate,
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


# --- setup: resume or start, data, model, optimizer -------------------------------------------------


@dataclass
class Start:
    """What a run starts from: its config and, on resume, the checkpoint, whose config, vocabulary and
    text encoder win; else the ``--text-encoder``'s encoder and vocabulary, if one is given."""

    config: TranslatorConfig
    ckpt: dict | None = None
    vocab: Vocab | TextCodec | None = None
    encoder: TextEncoder | None = None
    enc_info: dict | None = None


@dataclass
class TrainData:
    """The feature store, the vocabulary, and the training and validation examples over them."""

    features: FeatureStore
    vocab: Vocab | TextCodec
    report: SkipReport
    train_set: TranslatorDataset
    val_sets: dict[str, TranslatorDataset]


@dataclass
class TranslatorRun:
    """One run's live objects, made by ``start_run``; the loop moves ``step``."""

    config: TranslatorConfig
    data_dir: Path
    out_dir: Path
    split: str
    device: torch.device
    dist: Dist
    console: object
    data: TrainData
    enc_info: dict | None
    model: Translator
    net: torch.nn.Module  # the model, or its DDP wrapper
    optimizer: torch.optim.Optimizer
    collate: Collate
    feature_info: dict
    log: _Log
    step: int = 0

    @property
    def checkpoint_path(self) -> Path:
        return self.out_dir / CHECKPOINT_NAME


def starting_point(config: TranslatorConfig, resume: str | Path | None, text_encoder: str | Path | None,
                   vocab_txt: str | Path | None, steps: int | None) -> Start:
    """The checkpoint's config, vocabulary and text encoder on resume, else the ``--text-encoder``'s;
    ``steps`` overrides the config's either way."""
    start = Start(config)
    if resume is not None:
        start.ckpt = load_checkpoint(resume)
        start.config = TranslatorConfig.from_dict(start.ckpt["config"], source=f"{resume} config")
        start.vocab = checkpoint_vocab(start.ckpt)
        start.enc_info = start.ckpt.get("text_encoder")
        if start.enc_info:
            # its weights are the checkpoint's text_encoder.* tensors
            start.encoder, _ = text_encoder_from_info(start.enc_info)
    elif text_encoder is not None:
        start.encoder, tokenizer, start.enc_info = load_text_encoder(text_encoder, vocab_txt)
        start.vocab = TextCodec(tokenizer)
    if steps is not None:
        start.config = start.config.override(steps=steps)
    return start


def load_data(data_dir: Path, features_path: str | Path, split: str, val_splits: tuple[str, ...],
              start: Start, resume: str | Path | None, console) -> TrainData:
    """The training examples of ``split`` (the vocabulary built from them unless a text encoder brings
    its own; on resume it must be the checkpoint's), then each validation split's over that vocabulary."""
    config, ckpt, vocab = start.config, start.ckpt, start.vocab
    features = open_features(features_path, dim=config.feature_dim)
    if ckpt is not None and features.dim != ckpt["features"]["dim"]:
        raise DataError(features_path, "", f"features have {features.dim} dimensions, the checkpoint "
                        f"{resume} was trained on {ckpt['features']['dim']}",
                        "resume with the same --features")
    built_vocab, examples, report = _load_split(data_dir, split, vocab if start.encoder is not None else None,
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
    val_sets: dict[str, TranslatorDataset] = {}
    for vs in val_splits:
        _, val_examples, val_report = _load_split(data_dir, vs, vocab, features, config.max_len)
        _print_report(console, vs, val_report)
        if val_examples:
            val_sets[vs] = TranslatorDataset(val_examples, features)
    return TrainData(features, vocab, report, TranslatorDataset(examples, features), val_sets)


def build_model(start: Start, data: TrainData, device: torch.device, dist: Dist, resume: str | Path | None
                ) -> tuple[Translator, torch.optim.Optimizer, int]:
    """The seeded model (with its frozen text encoder) and its optimizer; on resume their states, the
    step and this rank's RNG states come from the checkpoint."""
    config, vocab, encoder = start.config, data.vocab, start.encoder
    torch.manual_seed(config.seed)
    shape = TranslatorShape(vocab_size=len(vocab), feature_dim=data.features.dim,
                            text_dim=encoder.hidden if encoder is not None else None)
    model = Translator(config, shape)
    if encoder is not None:
        model.attach_text_encoder(encoder, vocab.pad_id, vocab.bos_id, vocab.eos_id)
    model.to(device)
    # the frozen text encoder is not optimised
    optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=config.lr,
                                  weight_decay=config.weight_decay)
    step = 0
    if start.ckpt is not None:
        load_state_checked(model, start.ckpt["model"], str(resume), strict=True)
        optimizer.load_state_dict(start.ckpt["optimizer"])
        step = int(start.ckpt["step"])
        states = start.ckpt["rng"]
        set_rng_state(states[dist.rank] if dist.rank < len(states) else states[0])
    else:
        torch.manual_seed(stable_seed("translator-dropout", config.seed, dist.rank))
    return model, optimizer, step


def start_run(data_dir: Path, features_path: str | Path, out_dir: Path, *, config: TranslatorConfig,
              split: str, val_splits: tuple[str, ...], resume: str | Path | None, steps: int | None,
              text_encoder: str | Path | None, vocab_txt: str | Path | None, device: str,
              console) -> TranslatorRun:
    """Everything before the first step: device and ranks, starting point, data, model and optimizer,
    the run folder (a fresh run starts a new log and writes its config.json)."""
    torch_device = resolve_device(device)
    dist = init_distributed(torch_device.type)
    console = console if dist.main else None
    start = starting_point(config, resume, text_encoder, vocab_txt, steps)
    data = load_data(data_dir, features_path, split, val_splits, start, resume, console)
    model, optimizer, step = build_model(start, data, torch_device, dist, resume)
    config = start.config
    net = model
    if dist.world > 1:
        from torch.nn.parallel import DistributedDataParallel

        net = DistributedDataParallel(model, find_unused_parameters=True)
    out_dir.mkdir(parents=True, exist_ok=True)
    if dist.main and start.ckpt is None:
        (out_dir / LOG_NAME).unlink(missing_ok=True)
        (out_dir / "config.json").write_text(json.dumps(config.to_dict(), indent=2) + "\n")
    return TranslatorRun(
        config, data_dir, out_dir, split, torch_device, dist, console, data, start.enc_info, model, net,
        optimizer, collate=collate_for(data.vocab, close_text=start.encoder is not None,
                                       dsl_fallback=config.dsl_fallback),
        feature_info={"dim": data.features.dim, "file_dim": data.features.file_dim,
                      "path": str(Path(features_path).resolve())},
        log=_Log(out_dir / LOG_NAME if dist.main else None), step=step,
    )


# --- one step, log, evaluate, save ------------------------------------------------------------------


def train_step(run: TranslatorRun, batch: dict) -> tuple[float, float, float]:
    """One optimizer step on ``batch``; returns its (loss, SIG, DSL)."""
    config = run.config
    batch = {k: v.to(run.device) if torch.is_tensor(v) else v for k, v in batch.items()}
    out = run_batch(run.net, batch)
    loss, sig, dsl = losses(out, batch, config.alpha_sig, config.alpha_dsl, config.margin)
    run.optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if config.grad_clip > 0:
        torch.nn.utils.clip_grad_norm_(run.model.parameters(), config.grad_clip)
    run.optimizer.step()
    run.step += 1
    return float(loss.detach()), float(sig.detach()), float(dsl.detach())


class LossWindow:
    """Mean losses and seconds per step (all of it, and waiting for data) over one logging window."""

    def __init__(self) -> None:
        self._reset()

    def _reset(self) -> None:
        self.sums = {"loss": 0.0, "sig": 0.0, "dsl": 0.0, "data_s": 0.0, "step_s": 0.0}
        self.n = 0

    def add(self, values: tuple[float, float, float], data_s: float, step_s: float) -> None:
        for key, value in zip(("loss", "sig", "dsl"), values, strict=True):
            self.sums[key] += value
        self.sums["data_s"] += data_s
        self.sums["step_s"] += step_s
        self.n += 1

    def take(self) -> dict[str, float]:
        """The window's means; starts the next window."""
        means = {key: value / self.n for key, value in self.sums.items()}
        self._reset()
        return means


def log_train(run: TranslatorRun, tracker: Tracker, progress: JobProgress, means: dict[str, float]) -> None:
    """The training record of the current step: the window's mean losses, the learning rate, timings."""
    record = {"step": run.step, "loss": means["loss"], "sig": means["sig"], "dsl": means["dsl"],
              "lr": run.optimizer.param_groups[0]["lr"], "step_s": means["step_s"], "data_s": means["data_s"]}
    run.log.write(record)
    tracker.log("train", run.step, {k: v for k, v in record.items() if k != "step"}, rate="steps")
    progress.update(run.step, info=f"loss {record['loss']:.3f} sig {record['sig']:.3f} "
                    f"dsl {record['dsl']:.3f}")


def evaluate_run(run: TranslatorRun, tracker: Tracker) -> None:
    """Rank 0 evaluates every validation split at the current step; logs and prints the metrics."""
    if not run.dist.main or not run.data.val_sets:
        return
    for name, ds in run.data.val_sets.items():
        metrics = evaluate_dataset(run.model, ds, run.config.batch_size, run.config.eval_max_examples,
                                   collate_fn=run.collate)
        run.log.write({"step": run.step, "eval": name, **metrics})
        tracker.log(f"eval/{name}", run.step, metrics)
        tracker.flush()
        if run.console is not None:
            run.console.print(f"  step {run.step} {name}: token acc {metrics['sig_token_accuracy']:.3f} "
                              f"ppl {metrics['sig_perplexity']:.2f} "
                              f"DSL rank {metrics['dsl_ranking_accuracy']:.3f} "
                              f"landmark {metrics['landmark_accuracy']:.3f}", highlight=False)


def save(run: TranslatorRun) -> None:
    """Checkpoint the current step: model, optimizer, vocabulary, every rank's RNG states; rank 0 writes."""
    states = gather_rng_states(run.dist)
    if run.dist.main:
        save_checkpoint(run.checkpoint_path, model=run.model, optimizer=run.optimizer, vocab=run.data.vocab,
                        step=run.step, features=run.feature_info, rng=states, text_encoder=run.enc_info,
                        extra={"data": str(run.data_dir), "split": run.split,
                               "skipped": run.data.report.to_dict()})


# --- the loop ---------------------------------------------------------------------------------------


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
    run = start_run(Path(data_dir), features_path, Path(out_dir), config=config, split=split,
                    val_splits=val_splits, resume=resume, steps=steps, text_encoder=text_encoder,
                    vocab_txt=vocab_txt, device=device, console=console)
    config, console, main = run.config, run.console, run.dist.main
    sampler = StepBatches(len(run.data.train_set), config.batch_size, config.seed, run.dist.rank,
                          run.dist.world, start_step=run.step)
    loader = iter(_batches(run.data.train_set, sampler, config.num_workers, config.seed, run.collate))
    data_record = data_summary(run.data_dir, run.data.vocab, run.data.report, config.dsl_fallback)
    run.log.write({"data": data_record})
    if console is not None:
        console.print(data_line(data_record), highlight=False)
    tracker = Tracker(run.out_dir, enabled=main, wandb=wandb, config=config.to_dict(), start_step=run.step,
                      job="train-translator")
    progress = JobProgress("train-translator", config.steps, completed=run.step, unit="steps",
                           console=console, enabled=console is not None)
    window = LossWindow()
    run.model.train()
    with StopOnSignal() as stop, progress:
        while run.step < config.steps:
            t0 = time.perf_counter()
            batch = next(loader)
            t1 = time.perf_counter()
            values = train_step(run, batch)
            window.add(values, data_s=t1 - t0, step_s=time.perf_counter() - t0)
            step = run.step
            if step % config.log_every == 0 or step == config.steps:
                log_train(run, tracker, progress, window.take())
            progress.update(step)
            if step < config.steps and stop.requested(run.dist.world):
                save(run)  # Ctrl-C or pre-emption: keep every step done so far
                raise stop.interrupted(f"{run.checkpoint_path} (step {step} of {config.steps})",
                                       resume_command())
            if config.eval_every and step % config.eval_every == 0 and step < config.steps:
                evaluate_run(run, tracker)
            if config.checkpoint_every and step % config.checkpoint_every == 0 and step < config.steps:
                save(run)
    save(run)
    evaluate_run(run, tracker)
    tracker.close()
    if main and curve:
        from syfis.translator.plot import plot_curves

        plot_curves({"translator": run.out_dir / LOG_NAME}, run.out_dir / CURVE_NAME)
    barrier(run.dist)
    return run.checkpoint_path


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
