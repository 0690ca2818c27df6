"""Train the navigation agent: imitation + A2C, with SIG and SS through the translator (paper §3.4).

Reads top to bottom: ``start_run`` (resume or refuse -> data -> tokenizer and model, + pre-trained
translator, + optional PREVALENT weights -> optimizer -> resumed state), then ``train_step`` (teacher
rollout, sampled rollout, one optimizer step), ``evaluate_run``, ``save``, and ``train``, the loop that
calls them. Everything that defines a run is in ``AgentConfig``, saved in every checkpoint.

Data order is a pure function of (seed, iteration, rank), and checkpoints hold model, optimizer and RNG
states, so ``--resume`` continues exactly where a run stopped.

Distributed (DDP) on one machine or many::

    torchrun --nproc_per_node=2 -m syfis.cli.app train-agent --out runs/agent   # or: syfis train-agent ...

Each rank takes a disjoint slice of every global batch; rank 0 evaluates, logs and checkpoints.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from syfis.agent.checkpoint import (
    TranslatorInfo,
    build_agent,
    check_language_branch,
    load_checkpoint,
    load_pretrained_translator,
    load_pretrained_weights,
    save_checkpoint,
)
from syfis.agent.config import AgentConfig
from syfis.agent.evaluate import default_features, evaluate, write_predictions
from syfis.agent.model import NavigationAgent
from syfis.agent.rollout import EpisodeEncoder, sample_rollout, teacher_rollout
from syfis.agent.split_stats import SplitWindow
from syfis.data.datadir import DataDir
from syfis.errors import DataError, SyfisError
from syfis.features.stores import FeatureStore, open_features
from syfis.io.jsonio import dumps_finite
from syfis.navigation.env import NavEnv
from syfis.navigation.episodes import NavEpisode, SkipReport, load_split
from syfis.runtime.checkpointing import read_weights, rng_state, set_rng_state
from syfis.runtime.determinism import stable_seed
from syfis.runtime.devices import resolve_device
from syfis.runtime.distributed import Dist, barrier, gather_rng_states, init_distributed
from syfis.runtime.interrupts import StopOnSignal, resume_command
from syfis.runtime.progress import JobProgress
from syfis.runtime.tracking import Tracker
from syfis.text.pretrained import PRETRAINED_HINT, is_agent_checkpoint
from syfis.text.tokenizer import AgentTokenizer, WordPieceTokenizer, WordTokenizer, tokenizer_from_dict

LATEST = "latest.pt"
BEST = "best.pt"
LOG = "log.jsonl"


@dataclass
class TrainSetup:
    """Where the data and the optional initialisations come from."""

    data_dir: Path
    out_dir: Path
    features: Path | None = None  # default: the data dir's features/*.h5 (or *.tsv)
    train_files: list[Path] = field(default_factory=list)  # default: the dataset's train file; more = aug
    val_split: str = "val_unseen"
    translator: Path | None = None  # a `syfis train-translator` checkpoint
    pretrained: Path | None = None  # PREVALENT / Recurrent-VLN-BERT pytorch_model.bin
    vocab_txt: Path | None = None  # the BERT vocab.txt of those weights
    resume: bool = False
    val_file: Path | None = None  # default: the dataset's file of val_split
    strict_pretrained: bool = False  # a backbone tensor missing from --pretrained is an error
    allow_encoder_mismatch: bool = False  # warn, not refuse, when --translator read another language branch
    device: str = "auto"  # --device (syfis.runtime.devices)
    wandb: bool = False  # also log to Weights & Biases (syfis.runtime.tracking)


# --- data order -------------------------------------------------------------------------------------


def batch_indices(n: int, iteration: int, batch: int, dist: Dist, seed: int) -> list[int]:
    """This rank's examples at ``iteration``: a disjoint slice of the global batch; epochs are seeded
    permutations, so the order depends only on (seed, iteration, rank, world)."""
    out = []
    first = (iteration * dist.world + dist.rank) * batch
    perms: dict[int, np.ndarray] = {}
    for g in range(first, first + batch):
        epoch, pos = divmod(g, n)
        if epoch not in perms:
            perms[epoch] = np.random.default_rng(stable_seed(seed, "agent-epoch", epoch)).permutation(n)
        out.append(int(perms[epoch][pos]))
    return out


def learning_rate(config: AgentConfig, iteration: int) -> float:
    """The learning rate of the optimizer step at ``iteration`` (0-based): a pure function of the config,
    so a resumed run continues the schedule exactly."""
    if config.lr_schedule == "linear":
        return config.lr * (1.0 - iteration / config.iters)
    return config.lr


def clipped_parameters(agent: NavigationAgent) -> list[nn.Parameter]:
    """The parameters whose gradient norm ``grad_clip`` bounds: the navigator's, as Recurrent VLN-BERT
    and VLN-Trans clip ``vln_bert.parameters()`` only — not the critic (its own optimizer there) nor the
    translator (their speaker encoder / decoder, which holds the split projection)."""
    others = (agent.critic, agent.translator, getattr(agent, "split_head", None))
    own = {id(p) for m in others if m is not None for p in m.parameters()}
    return [p for p in agent.parameters() if p.requires_grad and id(p) not in own]


# --- loss -------------------------------------------------------------------------------------------


class NavigationLoss(nn.Module):
    """One training iteration's loss as a module, so DDP sees one forward per backward."""

    def __init__(self, agent: NavigationAgent) -> None:
        super().__init__()
        self.agent = agent

    def forward(
        self, env: NavEnv, episodes: list[NavEpisode], encoder: EpisodeEncoder, device: torch.device
    ) -> tuple[torch.Tensor, dict[str, float]]:
        c = self.agent.config
        parts = teacher_rollout(self.agent, env, episodes, encoder, device)
        total = c.il_weight * parts.losses["il"]
        if "sig" in parts.losses:
            total = total + c.sig_weight * parts.losses["sig"] + c.ss_weight * parts.losses["ss"]
        logs = {k: float(v.detach()) for k, v in parts.losses.items()} | dict(parts.stats)
        if c.rl_weight > 0:
            rl = sample_rollout(self.agent, env, episodes, encoder, device)
            total = total + c.rl_weight * rl.losses["rl"]
            logs |= {"rl": float(rl.losses["rl"].detach())} | rl.stats
        logs["loss"] = float(total.detach())
        return total, logs


# --- evaluation: syfis.agent.evaluate (it stands on its own; training imports it, never the reverse) ---


# --- setup ------------------------------------------------------------------------------------------


def make_tokenizer(setup: TrainSetup, train: list[NavEpisode], pretrained: dict | None) -> AgentTokenizer:
    """The tokenizer of ``--pretrained`` (read as ``pretrained``) when it is an agent checkpoint, a BERT
    vocab.txt WordPiece when given, else the project's word vocabulary of the training instructions."""
    if pretrained is not None and is_agent_checkpoint(pretrained):
        return tokenizer_from_dict(pretrained["tokenizer"])
    if setup.vocab_txt is not None:
        return WordPieceTokenizer.from_file(setup.vocab_txt)
    return WordTokenizer.build([ep.instruction for ep in train])


def parameter_groups(agent: NavigationAgent) -> list[dict]:
    """The trainable tensors; the split head's at ``lr * split_lr_scale`` when that is not 1."""
    c = agent.config
    head = {id(p) for p in agent.split_head.parameters()} if agent.translator is not None else set()
    rest = [p for p in agent.parameters() if p.requires_grad and id(p) not in head]
    if c.split_lr_scale == 1.0 or not head:
        return [{"params": [p for p in agent.parameters() if p.requires_grad], "lr_scale": 1.0}]
    return [{"params": rest, "lr_scale": 1.0},
            {"params": list(agent.split_head.parameters()), "lr": c.lr * c.split_lr_scale,
             "lr_scale": c.split_lr_scale}]


def no_episodes_error(file: Path, skips: SkipReport) -> DataError:
    """The error for a training file none of whose episodes can be trained on, naming the main reason."""
    if not skips.counts:
        return DataError(file, "", "the file holds no episodes", "pass an R2R-format episode file")
    reason, n = max(skips.counts.items(), key=lambda item: item[1])
    hint = "fix the file or leave it out"
    if "empty instruction list" in reason:
        hint = ("training needs instructions: a `syfis paths` file lists paths only; pass an R2R-format "
                "file with instructions")
    elif "no features" in reason:
        hint = "pass --features covering these scans"
    return DataError(file, "", f"no episode of this file can be trained on: {n} of {skips.total} skipped "
                     f"because {reason} (e.g. {'; '.join(skips.examples.get(reason, []))})", hint)


def _warn(line: str) -> None:
    print(f"warning: {line}", file=sys.stderr, flush=True)


def _log(out_dir: Path, record: dict) -> None:
    with open(out_dir / LOG, "a", encoding="utf-8") as fh:
        fh.write(dumps_finite(record) + "\n")


# --- setup: resume or refuse, data, model, optimizer -------------------------------------------------


@dataclass
class TrainData:
    """The episodes a run trains and evaluates on, the world they walk in, and what was skipped."""

    graphs: dict
    features: FeatureStore
    feature_path: Path
    train: list[NavEpisode]
    val: list[NavEpisode]
    skips: SkipReport


@dataclass
class AgentRun:
    """One run's live objects, made by ``start_run``; the loop moves ``best_spl``, ``history`` and
    ``last_metrics``."""

    config: AgentConfig
    setup: TrainSetup
    out_dir: Path
    device: torch.device
    dist: Dist
    data: TrainData
    agent: NavigationAgent
    tokenizer: AgentTokenizer
    translator_info: TranslatorInfo | None
    optimizer: torch.optim.Optimizer
    loss_module: nn.Module
    env: NavEnv
    encoder: EpisodeEncoder
    start_iter: int = 0
    best_spl: float = -1.0
    history: list[dict] = field(default_factory=list)
    last_metrics: dict = field(default_factory=dict)


def resume_or_refuse(
    config: AgentConfig, setup: TrainSetup, out_dir: Path
) -> tuple[AgentConfig, dict | None]:
    """On ``--resume``, the checkpoint's config (``iters`` may be raised to continue a finished run) and
    the checkpoint; else ``config`` and None, refusing an ``out_dir`` that already holds a run."""
    latest = out_dir / LATEST
    if not setup.resume:
        if latest.exists():
            raise SyfisError(f"{out_dir} already holds a run ({LATEST}); pass --resume to continue it or "
                             "choose another --out")
        return config, None
    if not latest.is_file():
        raise SyfisError(f"--resume: no {LATEST} in {out_dir}; start a run without --resume")
    ckpt = load_checkpoint(latest)
    config = AgentConfig.from_dict({**ckpt["config"], "iters": max(config.iters, ckpt["config"]["iters"])})
    return config, ckpt


def load_data(config: AgentConfig, setup: TrainSetup) -> TrainData:
    """The training episodes of every ``--train`` file (one that adds none is an error), then the
    validation split's, cut to ``eval_max_episodes``."""
    data = DataDir.open(setup.data_dir)
    graphs = data.graphs()
    feature_path = setup.features or default_features(data)
    features = open_features(feature_path)
    skips = SkipReport()
    train_eps: list[NavEpisode] = []
    for f in setup.train_files or [data.episodes_file(config.dataset, "train")]:
        file_skips = SkipReport()
        added = load_split(data, "train", features, file_skips, graphs, config.dataset, Path(f))
        if not added:  # a file that adds nothing is a mistake (wrong file, paths without instructions)
            raise no_episodes_error(Path(f), file_skips)
        train_eps.extend(added)
        skips.update(file_skips)
    val_eps = load_split(data, setup.val_split, features, skips, graphs, config.dataset, setup.val_file)
    if config.eval_max_episodes:
        val_eps = val_eps[: config.eval_max_episodes]
    return TrainData(graphs, features, feature_path, train_eps, val_eps, skips)


def pretrained_translator(
    setup: TrainSetup, data: TrainData
) -> tuple[nn.Module, TranslatorInfo, AgentTokenizer]:
    """The ``--translator`` checkpoint's translator, its info and tokenizer; it must have read features
    of this run's dimension."""
    if setup.translator is None:
        raise SyfisError(
            "this config uses the translator (use_translator: true): pass --translator CKPT "
            "(from `syfis train-translator`) or --no-translator"
        )
    translator, info, tokenizer = load_pretrained_translator(setup.translator)
    if info.feature_dim != data.features.dim:
        raise DataError(
            setup.translator,
            "features",
            f"the translator was trained on {info.feature_dim}-dimensional features but "
            f"{data.feature_path} holds {data.features.dim}",
            "use the feature file the translator was trained with",
        )
    return translator, info, tokenizer


def new_agent(
    config: AgentConfig, setup: TrainSetup, data: TrainData, dist: Dist
) -> tuple[NavigationAgent, AgentTokenizer, TranslatorInfo | None]:
    """A fresh agent: the pre-trained translator (when the config uses one), the tokenizer it and
    ``--pretrained`` agree on, and the ``--pretrained`` weights."""
    translator = translator_info = translator_tokenizer = None
    if config.use_translator:
        translator, translator_info, translator_tokenizer = pretrained_translator(setup, data)
    # read once: the tokenizer and the weights both come from it
    pretrained = (read_weights(setup.pretrained, PRETRAINED_HINT, "pretrained weights")
                  if setup.pretrained is not None else None)
    tokenizer = make_tokenizer(setup, data.train, pretrained)
    if translator_tokenizer is not None and translator_tokenizer.digest() != tokenizer.digest():
        if setup.pretrained is not None or setup.vocab_txt is not None:
            raise SyfisError(
                f"the translator {setup.translator} was pre-trained on the token states of another "
                "tokenizer than this run's (--pretrained / --vocab): pre-train it with "
                "--text-encoder set to the agent checkpoint (or weights) you initialise from"
            )
        tokenizer = translator_tokenizer  # its generation vocabulary is the agent's
    agent = NavigationAgent(config, len(tokenizer), data.features.dim + config.angle_dim, translator)
    if setup.pretrained is not None:
        load_pretrained_weights(
            agent,
            setup.pretrained,
            tokenizer,
            strict=setup.strict_pretrained,
            report=(lambda line: print(line, flush=True)) if dist.main else (lambda line: None),
            raw=pretrained,
        )
    if translator_info is not None:  # not on --resume: fine-tuning moves the branch on purpose
        check_language_branch(agent, translator_info, setup.pretrained, setup.allow_encoder_mismatch,
                              warn=_warn if dist.main else (lambda line: None))
    return agent, tokenizer, translator_info


def start_run(config: AgentConfig, setup: TrainSetup) -> AgentRun:
    """Everything before the first iteration: device and ranks, resume, data, seeded model, optimizer
    (with its state, the iteration and RNG states on resume), environment and encoder."""
    device = resolve_device(setup.device)
    dist = init_distributed(device.type)
    out_dir = Path(setup.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    config, resume_ckpt = resume_or_refuse(config, setup, out_dir)
    data = load_data(config, setup)
    torch.manual_seed(config.seed + dist.rank)
    np.random.seed((config.seed + dist.rank) % 2**32)
    if resume_ckpt is not None:
        agent, tokenizer, translator_info = build_agent(resume_ckpt, str(out_dir / LATEST))
    else:
        agent, tokenizer, translator_info = new_agent(config, setup, data, dist)
    if config.freeze_translator:
        agent.freeze_translator()
    agent.to(device)
    if agent.feature_dim != data.features.dim + config.angle_dim:
        raise DataError(
            data.feature_path,
            "",
            f"features are {data.features.dim}-dimensional but the checkpoint expects "
            f"{agent.feature_dim - config.angle_dim}",
        )
    # a frozen translator's tensors are not optimised at all
    optimizer = torch.optim.AdamW(parameter_groups(agent), lr=config.lr, weight_decay=config.weight_decay)
    run = AgentRun(config, setup, out_dir, device, dist, data, agent, tokenizer, translator_info, optimizer,
                   loss_module=NavigationLoss(agent),
                   env=NavEnv(data.graphs, data.features, config.max_actions),
                   encoder=EpisodeEncoder(tokenizer, config.max_instr_len, config.blank_instructions))
    if resume_ckpt is not None:
        optimizer.load_state_dict(resume_ckpt["optimizer"])
        run.start_iter = resume_ckpt["iteration"]
        run.best_spl = resume_ckpt["extra"].get("best_spl", -1.0)
        rngs = resume_ckpt["rng"]
        set_rng_state(rngs[dist.rank] if dist.rank < len(rngs) else rngs[0])
    if dist.world > 1:
        run.loss_module = nn.parallel.DistributedDataParallel(run.loss_module, find_unused_parameters=True)
    return run


# --- one step, evaluate, save -----------------------------------------------------------------------


def train_step(run: AgentRun, iteration: int) -> dict[str, float]:
    """One optimizer step on this rank's batch of ``iteration``; returns its logged losses and stats."""
    config, optimizer = run.config, run.optimizer
    run.agent.train()
    batch = [run.data.train[i]
             for i in batch_indices(len(run.data.train), iteration, config.batch_size, run.dist, config.seed)]
    loss, logs = run.loss_module(run.env, batch, run.encoder, run.device)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if config.grad_clip > 0:
        nn.utils.clip_grad_norm_(clipped_parameters(run.agent), config.grad_clip)
    for group in optimizer.param_groups:
        # the schedule, times the group's own scale (the split head's split_lr_scale)
        group["lr"] = learning_rate(config, iteration) * group.get("lr_scale", 1.0)
    optimizer.step()
    return logs


def log_train(run: AgentRun, tracker: Tracker, done: int, logs: dict, window: dict, seconds: float) -> None:
    """The training record of iteration ``done``: its losses and the window's ss / ss_prior."""
    _log(run.out_dir, {"train": {"iter": done, "time": round(seconds, 2), **logs, **window}})
    tracker.log("train", done, {**logs, **window, "lr": run.optimizer.param_groups[0]["lr"]},
                rate="iterations")


def evaluate_run(run: AgentRun, tracker: Tracker, iteration: int) -> dict:
    """Evaluate on the validation split without moving the training RNGs; log the metrics (and write
    the predictions when ``eval_predictions``) and keep ``best.pt`` at the best SPL."""
    setup = run.setup
    saved = rng_state()
    metrics, preds = evaluate(run.agent, run.data.val, run.env, run.encoder, run.config.batch_size,
                              run.device)
    set_rng_state(saved)
    if run.config.eval_predictions:
        write_predictions(run.out_dir / "predictions" / f"{setup.val_split}_{iteration}.json", preds)
    record = {"iter": iteration, "split": setup.val_split, **metrics}
    _log(run.out_dir, {"eval": record})
    tracker.log(f"eval/{setup.val_split}", iteration, metrics)
    tracker.flush()
    run.history.append(record)
    run.last_metrics = metrics
    if metrics["SPL"] > run.best_spl:
        run.best_spl = metrics["SPL"]
        save(run, run.out_dir / BEST, iteration, gather=False)
    return metrics


def save(run: AgentRun, path: Path, iteration: int, gather: bool = True) -> None:
    """Checkpoint model, optimizer, tokenizer and RNG states (every rank's when ``gather``); rank 0 writes."""
    rng = gather_rng_states(run.dist) if gather else [rng_state()]
    if run.dist.main:
        features, skips = run.data.features, run.data.skips
        save_checkpoint(
            path,
            model=run.agent,
            optimizer=run.optimizer,
            tokenizer=run.tokenizer,
            iteration=iteration,
            features={"dim": features.dim, "file_dim": features.file_dim, "path": str(run.data.feature_path)},
            translator=run.translator_info,
            rng=rng,
            extra={"best_spl": run.best_spl, "val_split": run.setup.val_split, "skipped": dict(skips.counts)},
        )


# --- the loop ---------------------------------------------------------------------------------------


def train(config: AgentConfig, setup: TrainSetup, progress: bool = True) -> dict:
    """Run (or resume) a training run; returns a summary (final metrics, skips, paths)."""
    run = start_run(config, setup)
    config, out_dir, dist = run.config, run.out_dir, run.dist
    tracker = Tracker(out_dir, enabled=dist.main, wandb=setup.wandb, config=config.to_dict(),
                      start_step=run.start_iter, job="train-agent")
    bar = JobProgress("train-agent", config.iters, completed=run.start_iter, unit="iterations",
                      enabled=progress and dist.main)
    t0 = time.time()
    split_window = SplitWindow()  # ss / ss_prior over each logging window (not one iteration's)
    with StopOnSignal() as stop, bar, tracker:
        for it in range(run.start_iter, config.iters):
            logs = train_step(run, it)
            done = it + 1
            split_window.add(logs)
            if dist.main and (done % config.log_every == 0 or done == config.iters):
                log_train(run, tracker, done, logs, split_window.take(), time.time() - t0)
            bar.update(done, info=f"loss {logs['loss']:.3f}")
            if config.eval_every and (done % config.eval_every == 0 or done == config.iters) and dist.main:
                sr = evaluate_run(run, tracker, done)["SR"]
                bar.update(done, info=f"loss {logs['loss']:.3f} {setup.val_split} SR {sr:.3f}")
            # Ctrl-C or pre-emption: checkpoint every iteration done so far, then stop
            stopping = done < config.iters and stop.requested(dist.world)
            if stopping or done % config.checkpoint_every == 0 or done == config.iters:
                save(run, out_dir / LATEST, done)
            if stopping:
                raise stop.interrupted(f"{out_dir / LATEST} (iteration {done} of {config.iters})",
                                       resume_command())
    barrier(dist)
    return {
        "iterations": config.iters,
        "train_episodes": len(run.data.train),
        "val_episodes": len(run.data.val),
        "skipped": run.data.skips.lines(),
        "final": run.last_metrics,
        "history": run.history,
        "out": str(out_dir),
        "seconds": time.time() - t0,
        "model": run.agent,
    }
