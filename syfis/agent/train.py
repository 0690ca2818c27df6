"""Train the navigation agent: imitation + A2C, with SIG and SS through the translator (paper §3.4).

Reads top to bottom: data -> tokenizer -> model (+ pre-trained translator, + optional PREVALENT weights)
-> optimizer -> (resume) -> loop {teacher rollout, sampled rollout, one optimizer step, log, evaluate,
checkpoint}. Everything that defines a run is in ``AgentConfig``, saved in every checkpoint.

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
from syfis.features.stores import open_features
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


def train(config: AgentConfig, setup: TrainSetup, progress: bool = True) -> dict:
    """Run (or resume) a training run; returns a summary (final metrics, skips, paths)."""
    device = resolve_device(setup.device)
    dist = init_distributed(device.type)
    out_dir = Path(setup.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)

    # resume: the checkpoint's config wins (iters may be raised to continue a finished run)
    resume_ckpt = None
    if setup.resume:
        latest = out_dir / LATEST
        if not latest.is_file():
            raise SyfisError(f"--resume: no {LATEST} in {out_dir}; start a run without --resume")
        resume_ckpt = load_checkpoint(latest)
        config = AgentConfig.from_dict(
            {**resume_ckpt["config"], "iters": max(config.iters, resume_ckpt["config"]["iters"])}
        )
    elif (out_dir / LATEST).exists():
        raise SyfisError(
            f"{out_dir} already holds a run ({LATEST}); pass --resume to continue it or choose another --out"
        )

    # data
    data = DataDir.open(setup.data_dir)
    graphs = data.graphs()
    feature_path = setup.features or default_features(data)
    features = open_features(feature_path)
    skips = SkipReport()
    train_files = setup.train_files or [data.episodes_file(config.dataset, "train")]
    train_eps: list[NavEpisode] = []
    for f in train_files:
        file_skips = SkipReport()
        added = load_split(data, "train", features, file_skips, graphs, config.dataset, Path(f))
        if not added:  # a file that adds nothing is a mistake (wrong file, paths without instructions)
            raise no_episodes_error(Path(f), file_skips)
        train_eps.extend(added)
        skips.update(file_skips)
    val_eps = load_split(data, setup.val_split, features, skips, graphs, config.dataset, setup.val_file)
    if config.eval_max_episodes:
        val_eps = val_eps[: config.eval_max_episodes]

    # model
    torch.manual_seed(config.seed + dist.rank)
    np.random.seed((config.seed + dist.rank) % 2**32)
    feature_dim = features.dim + config.angle_dim
    translator_info = None
    if resume_ckpt is not None:
        agent, tokenizer, translator_info = build_agent(resume_ckpt, str(out_dir / LATEST))
    else:
        translator = translator_tokenizer = None
        if config.use_translator:
            if setup.translator is None:
                raise SyfisError(
                    "this config uses the translator (use_translator: true): pass --translator CKPT "
                    "(from `syfis train-translator`) or --no-translator"
                )
            translator, translator_info, translator_tokenizer = load_pretrained_translator(setup.translator)
            if translator_info.feature_dim != features.dim:
                raise DataError(
                    setup.translator,
                    "features",
                    f"the translator was trained on "
                    f"{translator_info.feature_dim}-dimensional features but {feature_path} holds "
                    f"{features.dim}",
                    "use the feature file the translator was trained with",
                )
        # read once: the tokenizer and the weights both come from it
        pretrained = (read_weights(setup.pretrained, PRETRAINED_HINT, "pretrained weights")
                      if setup.pretrained is not None else None)
        tokenizer = make_tokenizer(setup, train_eps, pretrained)
        if translator_tokenizer is not None and translator_tokenizer.digest() != tokenizer.digest():
            if setup.pretrained is not None or setup.vocab_txt is not None:
                raise SyfisError(
                    f"the translator {setup.translator} was pre-trained on the token states of another "
                    "tokenizer than this run's (--pretrained / --vocab): pre-train it with "
                    "--text-encoder set to the agent checkpoint (or weights) you initialise from"
                )
            tokenizer = translator_tokenizer  # its generation vocabulary is the agent's
        agent = NavigationAgent(config, len(tokenizer), feature_dim, translator)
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
    if config.freeze_translator:
        agent.freeze_translator()
    agent.to(device)
    if agent.feature_dim != feature_dim:
        raise DataError(
            feature_path,
            "",
            f"features are {features.dim}-dimensional but the checkpoint expects "
            f"{agent.feature_dim - config.angle_dim}",
        )
    # a frozen translator's tensors are not optimised at all
    optimizer = torch.optim.AdamW(
        parameter_groups(agent), lr=config.lr, weight_decay=config.weight_decay
    )
    start_iter, best_spl, history = 0, -1.0, []
    if resume_ckpt is not None:
        optimizer.load_state_dict(resume_ckpt["optimizer"])
        start_iter = resume_ckpt["iteration"]
        best_spl = resume_ckpt["extra"].get("best_spl", -1.0)
        rngs = resume_ckpt["rng"]
        set_rng_state(rngs[dist.rank] if dist.rank < len(rngs) else rngs[0])
    loss_module: nn.Module = NavigationLoss(agent)
    if dist.world > 1:
        loss_module = nn.parallel.DistributedDataParallel(loss_module, find_unused_parameters=True)

    env = NavEnv(graphs, features, config.max_actions)
    encoder = EpisodeEncoder(tokenizer, config.max_instr_len, config.blank_instructions)
    features_meta = {"dim": features.dim, "file_dim": features.file_dim, "path": str(feature_path)}

    def checkpoint(path: Path, iteration: int, gather: bool = True) -> None:
        rng = gather_rng_states(dist) if gather else [rng_state()]
        if dist.main:
            save_checkpoint(
                path,
                model=agent,
                optimizer=optimizer,
                tokenizer=tokenizer,
                iteration=iteration,
                features=features_meta,
                translator=translator_info,
                rng=rng,
                extra={"best_spl": best_spl, "val_split": setup.val_split, "skipped": dict(skips.counts)},
            )

    def run_eval(iteration: int) -> dict:
        saved = rng_state()
        metrics, preds = evaluate(agent, val_eps, env, encoder, config.batch_size, device)
        set_rng_state(saved)
        if config.eval_predictions:
            write_predictions(out_dir / "predictions" / f"{setup.val_split}_{iteration}.json", preds)
        record = {"iter": iteration, "split": setup.val_split, **metrics}
        _log(out_dir, {"eval": record})
        tracker.log(f"eval/{setup.val_split}", iteration, metrics)
        tracker.flush()
        history.append(record)
        return metrics

    tracker = Tracker(out_dir, enabled=dist.main, wandb=setup.wandb, config=config.to_dict(),
                      start_step=start_iter, job="train-agent")
    bar = JobProgress("train-agent", config.iters, completed=start_iter, unit="iterations",
                      enabled=progress and dist.main)
    t0 = time.time()
    last_metrics: dict = {}
    split_window = SplitWindow()  # ss / ss_prior over each logging window (not one iteration's)
    with StopOnSignal() as stop, bar, tracker:
        for it in range(start_iter, config.iters):
            agent.train()
            batch = [
                train_eps[i] for i in batch_indices(len(train_eps), it, config.batch_size, dist, config.seed)
            ]
            loss, logs = loss_module(env, batch, encoder, device)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if config.grad_clip > 0:
                nn.utils.clip_grad_norm_(clipped_parameters(agent), config.grad_clip)
            for group in optimizer.param_groups:
                # the schedule, times the group's own scale (the split head's split_lr_scale)
                group["lr"] = learning_rate(config, it) * group.get("lr_scale", 1.0)
            optimizer.step()
            done = it + 1
            split_window.add(logs)
            if dist.main and (done % config.log_every == 0 or done == config.iters):
                window = split_window.take()
                _log(out_dir, {"train": {"iter": done, "time": round(time.time() - t0, 2), **logs,
                                         **window}})
                tracker.log("train", done, {**logs, **window, "lr": optimizer.param_groups[0]["lr"]},
                            rate="iterations")
            bar.update(done, info=f"loss {logs['loss']:.3f}")
            is_eval = config.eval_every and (done % config.eval_every == 0 or done == config.iters)
            if is_eval and dist.main:
                last_metrics = run_eval(done)
                if last_metrics["SPL"] > best_spl:
                    best_spl = last_metrics["SPL"]
                    checkpoint(out_dir / BEST, done, gather=False)
                sr = last_metrics["SR"]
                bar.update(done, info=f"loss {logs['loss']:.3f} {setup.val_split} SR {sr:.3f}")
            # Ctrl-C or pre-emption: checkpoint every iteration done so far, then stop
            stopping = done < config.iters and stop.requested(dist.world)
            if stopping or done % config.checkpoint_every == 0 or done == config.iters:
                checkpoint(out_dir / LATEST, done)
            if stopping:
                raise stop.interrupted(f"{out_dir / LATEST} (iteration {done} of {config.iters})",
                                       resume_command())
    barrier(dist)
    return {
        "iterations": config.iters,
        "train_episodes": len(train_eps),
        "val_episodes": len(val_eps),
        "skipped": skips.lines(),
        "final": last_metrics,
        "history": history,
        "out": str(out_dir),
        "seconds": time.time() - t0,
        "model": agent,
    }
