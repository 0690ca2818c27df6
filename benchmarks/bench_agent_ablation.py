"""Ablation v3 (issue 26): does the translator help a navigation agent, at convergence? Pre-registered in
docs/agent.md ("Ablation v3"); the defaults below are that protocol.

Per seed: (1) one shared baseline Recurrent VLN-BERT from scratch (stage 1, seed 0); (2) translators
pre-trained on the world's SyFiS train split reading stage 1's frozen language branch — ``seeing`` (SIG +
DSL), ``blind`` (the same, visual features zeroed) and, for the Table-4 rows, ``sig`` (SIG only);
(3) from stage 1's weights every row trains the same further iterations, evaluated every
``--eval-every`` on the held-out houses:

- ``baseline``: no translator (the control with the same initialisation and budget);
- ``full``: VLN-Trans — the seeing translator, fine-tuned with SIG + SS;
- ``blind``: the same with the blind translator (capacity without grounding);
- ``frozen_sig`` / ``frozen_sigdsl`` (the paper's Table 4, rows 1-2; ``--table4-seeds``): the SIG / SIG +
  DSL translator kept fixed, β2 = β3 = 0.

A run's score is the mean SR and SPL of its last ``--score-last`` evaluations; rows are compared by paired
differences over seeds (t-interval, n − 1 df) and by a bootstrap over the held-out paths.

**Resumable run by run.** Every finished run writes its result (evaluations, training curve, CPU and wall
seconds, command, per-path scores of its scored evaluations, the split head's held-out SS) atomically to
``--results`` (default ``benchmarks/results/ablation_v3/``, committed); a rerun skips every run whose
result is there. Checkpoints stay in ``--work``; when a later session has lost them, the stage-1 model and
the translators an unfinished run needs are trained again (deterministic; their recorded weight digests
must match, or the driver stops)::

    nice -n 15 python benchmarks/bench_agent_ablation.py run --work $WORK/ablation_v3 --data-dir aw \
        --syfis syfis-aw
    python benchmarks/bench_agent_ablation.py report
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
V3 = RESULTS / "ablation_v3"

# translator pre-training per kind; "blind" zeroes the visual features
TRANSLATORS = {"seeing": {"alpha_dsl": 1.0}, "blind": {"alpha_dsl": 1.0, "blind_vision": True},
               "sig": {"alpha_dsl": 0.0}}
# SS as docs/agent.md "SS" measured it to learn: the split head reads the agent's state, at 10 x the
# learning rate, with β3 = 1 (departures from the paper's 0.1, stated in the protocol)
SPLIT = dict(split_reads_state=True, split_lr_scale=10.0, ss_weight=1.0)
# in-agent SIG weight β2 (protocol v3: docs/agent.md "Ablation v3", from issue 26's measurement)
SIG_WEIGHT = 1e-4  # the authors' (r2r_src_navigator/agent.py: 0.0001 x the step's SIG, summed / batch)
ROWS: dict[str, dict | None] = {
    "baseline": None,
    "full": dict(translator="seeing", freeze_translator=False, sig_weight=SIG_WEIGHT, **SPLIT),
    "blind": dict(translator="blind", freeze_translator=False, sig_weight=SIG_WEIGHT, **SPLIT),
    # Table 4 rows 1-2: β2 = β3 = 0 (the split head, fresh, moves only with the navigation loss)
    "frozen_sig": dict(translator="sig", freeze_translator=True, sig_weight=0.0,
                       **{**SPLIT, "ss_weight": 0.0}),
    "frozen_sigdsl": dict(translator="seeing", freeze_translator=True, sig_weight=0.0,
                          **{**SPLIT, "ss_weight": 0.0}),
}
TABLE4 = ("frozen_sig", "frozen_sigdsl")
COMPARISONS = {"full - baseline": ("full", "baseline"), "full - blind": ("full", "blind"),
               "blind - baseline": ("blind", "baseline"), "frozen_sig - baseline": ("frozen_sig", "baseline"),
               "frozen_sigdsl - baseline": ("frozen_sigdsl", "baseline")}
PAPER_SMALLEST_GAIN = 2.0  # SR points: the refutation threshold of the decision rule
LEVELLED_SR = 1.0  # check 1: the baseline's last two scoring windows differ by less than this
LOOKUP_SS = 0.416  # check 2: the position x progress lookup's held-out SS on this world (split_head.json)
# two-sided 95 % Student t quantiles t_0.975(df), df = 1 … 30 (standard tables); beyond, the normal's
T95 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
       2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
       2.045, 2.042]


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "syfis.cli.app", *args]


def write_json(path: Path, obj: dict) -> Path:
    """Written to a temporary name and renamed: a result file is complete or absent."""
    from syfis.io.jsonio import dumps_finite

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(dumps_finite(obj, indent=1) + "\n")
    os.replace(tmp, path)
    return path


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def weights_digest(checkpoint: Path) -> str:
    from syfis.runtime.checkpointing import read_weights, state_digest

    return state_digest(read_weights(checkpoint, "", "checkpoint")["model"])


# --- running ----------------------------------------------------------------------------------------


def _run(cmd: list[str], out: Path) -> tuple[int, float, float]:
    """(exit status, wall s, CPU s of the child: user + sys) of one command."""
    t0 = time.time()
    with open(out, "w") as fh:
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT,
                                env={**os.environ, "OMP_NUM_THREADS": "1"})
        _, status, usage = os.wait4(proc.pid, 0)
    return os.waitstatus_to_exitcode(status), time.time() - t0, usage.ru_utime + usage.ru_stime


@dataclass
class Task:
    """One run: its folder in the work dir, its result file, the command, the tasks whose checkpoints it
    reads, and ``finish(task, cost) -> result`` that reads the finished run into its result."""

    name: str
    run_dir: Path
    result: Path
    command: list[str]
    finish: Callable[[Task, dict], dict]
    checkpoint: str = "latest.pt"
    needs: list[Task] = field(default_factory=list)
    producer: bool = False  # stage 1 or a translator: run only when an unfinished run needs its checkpoint

    def finished(self) -> bool:
        return self.result.exists()

    def shown(self) -> str:
        """The command as the result files record it: the work folder (this machine's) written WORK."""
        return " ".join(["python", *self.command[1:]]).replace(str(self.run_dir.parent), "WORK")

    def usable(self) -> bool:
        """Its result and the checkpoint dependants read are both there."""
        return self.finished() and (self.run_dir / self.checkpoint).exists()


def wanted(tasks: list[Task]) -> list[Task]:
    """The agent runs without a result, and every producer they need whose checkpoint is not at hand,
    in plan order (a producer before its dependants)."""
    out: list[Task] = []

    def add(t: Task) -> None:
        for n in t.needs:
            if not n.usable():
                add(n)
        if t not in out:
            out.append(t)

    for t in tasks:
        if not t.producer and not t.finished():
            add(t)
    return out


def run_all(tasks: list[Task], jobs: int, log) -> None:
    """Run the wanted tasks, ``jobs`` at a time, each as soon as the tasks it needs are usable; a failed
    task writes ``<run>.failed`` in the work dir and its dependants are not run."""
    lock = threading.Condition()
    pending = wanted(tasks)
    failed: set[str] = set()
    log(f"{len(pending)} runs to do: {', '.join(t.name for t in pending)}")

    def next_task() -> Task | None:
        with lock:
            while pending:
                for k, t in enumerate(pending):
                    if any(n.name in failed for n in t.needs):
                        failed.add(t.name)
                        pending.pop(k)
                        break
                    if all(n.usable() for n in t.needs):
                        return pending.pop(k)
                else:
                    lock.wait(timeout=10)
            return None

    def worker() -> None:
        while (task := next_task()) is not None:
            if task.run_dir.exists():  # an interrupted earlier attempt: start the run afresh
                shutil.rmtree(task.run_dir)
            task.run_dir.parent.mkdir(parents=True, exist_ok=True)
            rc, wall, cpu = _run(task.command, task.run_dir.with_suffix(".out"))
            log(f"rc {rc} in {wall:.0f} s wall, {cpu:.0f} s CPU: {task.name}")
            cost = {"rc": rc, "wall_s": round(wall, 1), "cpu_s": round(cpu, 1),
                    "command": task.shown()}
            try:
                if rc != 0:
                    raise RuntimeError(f"exit status {rc}: see {task.run_dir.with_suffix('.out')}")
                result = task.finish(task, cost)
            except Exception as exc:  # noqa: BLE001 - recorded, and the dependants are skipped
                write_json(task.run_dir.with_suffix(".failed"), {**cost, "error": str(exc)})
                log(f"FAILED {task.name}: {exc}")
                with lock:
                    failed.add(task.name)
                    lock.notify_all()
                continue
            write_json(task.result, result)
            with lock:
                lock.notify_all()

    threads = [threading.Thread(target=worker) for _ in range(jobs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if failed:
        raise SystemExit(f"failed: {', '.join(sorted(failed))}")


def first_instructions(data_dir: str, out: Path) -> Path:
    """val_unseen with each path's first instruction only: every held-out path, a third of the evaluation
    cost (the path bootstrap resamples paths, so more paths matter more than more instructions per path)."""
    from syfis.data.datadir import DataDir

    records = json.loads(DataDir.open(data_dir).episodes_file("r2r", "val_unseen").read_text())
    return write_json(out, [{**r, "instructions": r["instructions"][:1]} for r in records])


# --- report -----------------------------------------------------------------------------------------


def t95(df: int) -> float:
    return T95[df - 1] if df <= len(T95) else 1.96


def paired(values: list[float]) -> dict:
    n = len(values)
    mean = float(np.mean(values)) if n else float("nan")
    se = float(np.std(values, ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
    half = t95(n - 1) * se if n > 1 else float("nan")
    return {"n": n, "mean": mean, "se": se, "df": n - 1, "interval": [mean - half, mean + half],
            "per_seed": values}


class PathScores:
    """Per held-out path, each run's summed SR / SPL over its scored evaluations: for the bootstrap."""

    def __init__(self, data_dir: str, split: str, file: str | None = None) -> None:
        from syfis.agent.evaluate import default_features
        from syfis.data.datadir import DataDir
        from syfis.features.stores import open_features
        from syfis.navigation.episodes import SkipReport, load_split

        data = DataDir.open(data_dir)
        self.graphs = data.graphs()
        eps = load_split(data, split, open_features(default_features(data)), SkipReport(), self.graphs,
                         file=Path(file) if file else None)
        self.episodes = {ep.instr_id: ep for ep in eps}
        self.paths = sorted({self.path_of(i) for i in self.episodes})
        self.index = {p: k for k, p in enumerate(self.paths)}
        self.count = np.zeros(len(self.paths))
        for i in self.episodes:
            self.count[self.index[self.path_of(i)]] += 1

    @staticmethod
    def path_of(instr_id: str) -> str:
        return instr_id.rsplit("_", 1)[0]

    def sums(self, prediction_files: list[Path]) -> np.ndarray:
        """(2, paths): SR and SPL summed over each path's episodes, averaged over the files."""
        from syfis.navigation.metrics import score_trajectory

        out = np.zeros((2, len(self.paths)))
        for f in prediction_files:
            for p in json.loads(f.read_text()):
                ep = self.episodes[p["instr_id"]]
                s = score_trajectory(self.graphs[ep.scan], ep.path, [v[0] for v in p["trajectory"]],
                                     ep.instr_id)
                k = self.index[self.path_of(ep.instr_id)]
                out[0, k] += s.SR
                out[1, k] += s.SPL
        return out / len(prediction_files)


def decide(comparisons: dict, wanted_n: int) -> tuple[str, str]:
    """The pre-registered rule (docs/agent.md) on SR: (decision, reason)."""
    fb, fl = comparisons.get("full - baseline"), comparisons.get("full - blind")
    if fb is None or fl is None:
        return "inconclusive", "the full, baseline and blind rows are not all complete"
    b, c = fb["SR"], fl["SR"]
    n = min(b["n"], c["n"])
    short = f" (only {n} of {wanted_n} planned seeds)" if n < wanted_n else ""
    if b["n"] < 2 or c["n"] < 2:
        return "inconclusive", "fewer than 2 paired seeds" + short
    if b["mean"] > 2 * b["se"] and c["mean"] > 2 * c["se"]:
        return "confirmed", (f"full - baseline {b['mean']:+.2f} SR > 2 SE ({2 * b['se']:.2f}) and "
                             f"full - blind {c['mean']:+.2f} > 2 SE ({2 * c['se']:.2f})" + short)
    if b["interval"][1] < PAPER_SMALLEST_GAIN:
        return "refuted", (f"the 95 % t-interval of full - baseline [{b['interval'][0]:+.2f}, "
                           f"{b['interval'][1]:+.2f}] SR lies below +{PAPER_SMALLEST_GAIN:g}" + short)
    reasons = []
    if not b["mean"] > 2 * b["se"]:
        reasons.append(f"full - baseline {b['mean']:+.2f} SR is within 2 SE ({2 * b['se']:.2f})")
    elif not c["mean"] > 2 * c["se"]:
        reasons.append(f"full beats the baseline ({b['mean']:+.2f} > 2 SE) but not the blind control "
                       f"({c['mean']:+.2f}, 2 SE {2 * c['se']:.2f}): capacity is not separated from "
                       "grounding")
    reasons.append(f"and its 95 % interval [{b['interval'][0]:+.2f}, {b['interval'][1]:+.2f}] reaches "
                   f"+{PAPER_SMALLEST_GAIN:g} SR")
    return "inconclusive", "; ".join(reasons) + short


# --- what a finished run leaves: its result ---------------------------------------------------------


def _evals(run: Path) -> list[dict]:
    return [r["eval"] for r in read_jsonl(run / "log.jsonl") if "eval" in r]


def _checked_digest(task: Task, cost: dict) -> dict:
    """A producer's weights digest; a producer re-trained for a later session must give the same one."""
    digest = weights_digest(task.run_dir / task.checkpoint)
    if task.result.exists():
        earlier = json.loads(task.result.read_text())
        if earlier.get("digest") != digest:
            if not ACCEPT_RETRAINED:
                raise RuntimeError(f"{task.name} trained again gives weights {digest}, the recorded result "
                                   f"{earlier.get('digest')}: the runs would not continue the same "
                                   "experiment (--accept-retrained continues with the new weights, recording "
                                   "both)")
            return {**cost, "digest": digest, "earlier": earlier}
    return {**cost, "digest": digest}


ACCEPT_RETRAINED = False  # set by ``run --accept-retrained``


def finish_stage1(task: Task, cost: dict) -> dict:
    return {**_checked_digest(task, cost), "evals": _evals(task.run_dir)}


def finish_translator(task: Task, cost: dict) -> dict:
    log = read_jsonl(task.run_dir / "log.jsonl")
    return {**_checked_digest(task, cost), "checkpoint": "checkpoint.pt",
            "train_curve": [r for r in log if "sig" in r and "eval" not in r],
            "evals": [r for r in log if "eval" in r]}


def make_finish_agent(args: argparse.Namespace, scorer: Callable[[], PathScores]):
    def finish_agent(task: Task, cost: dict) -> dict:
        run = task.run_dir
        evals = _evals(run)
        scored = evals[-args.score_last:]
        files = [run / "predictions" / f"val_unseen_{e['iter']}.json" for e in scored]
        sums = scorer().sums(files)
        curve = [{k: r["train"].get(k) for k in ("iter", "il", "sig", "ss", "ss_prior", "loss")}
                 for r in read_jsonl(run / "log.jsonl") if "train" in r]
        result = {**cost, "evals": evals, "train_curve": curve, "scored_iters": [e["iter"] for e in scored],
                  "path_sums": {"paths": scorer().paths, "count": scorer().count.tolist(),
                                "SR": sums[0].tolist(),
                                "SPL": sums[1].tolist()}}
        if args.split_check and not task.name.startswith(("baseline", "frozen")):
            result["held_out_ss"] = held_out_ss(run / "latest.pt", args.data_dir)
        return result

    return finish_agent


def held_out_ss(checkpoint: Path, data_dir: str, split: str = "val_seen") -> dict:
    """The split head's BCE on the held-out steps with alignments, and its constant prior (check 2)."""
    import torch

    from syfis.agent.checkpoint import build_agent, load_checkpoint
    from syfis.agent.evaluate import default_features
    from syfis.agent.rollout import EpisodeEncoder
    from syfis.agent.split_stats import split_tokens
    from syfis.data.datadir import DataDir
    from syfis.features.stores import open_features
    from syfis.navigation.env import NavEnv
    from syfis.navigation.episodes import SkipReport, load_split

    torch.set_num_threads(1)
    agent, tokenizer, _ = build_agent(load_checkpoint(checkpoint), str(checkpoint))
    data = DataDir.open(data_dir)
    graphs = data.graphs()
    features = open_features(default_features(data))
    tokens = split_tokens(agent, NavEnv(graphs, features, agent.config.max_actions),
                          load_split(data, split, features, SkipReport(), graphs),
                          EpisodeEncoder(tokenizer, agent.config.max_instr_len), 64, torch.device("cpu"))
    return {"split": split, "tokens": len(tokens.target), "ss": tokens.head_bce(),
            "ss_prior": tokens.prior_bce()}


# --- the plan ---------------------------------------------------------------------------------------


def row_seeds(args: argparse.Namespace, row: str) -> list[int]:
    return [s for s in args.seeds if s in args.table4_seeds] if row in TABLE4 else list(args.seeds)


def plan(args: argparse.Namespace) -> list[Task]:
    """Every task in the order to run them: the three main rows seed by seed, so finished seeds accumulate
    when the budget runs out, then the Table-4 rows seed by seed (the decision needs the main rows at every
    seed; Table 4 needs only four)."""
    w, res = Path(args.work), Path(args.results)
    data = ["--data-dir", args.data_dir, "--threads", "1"]
    if args.val_episodes:
        data += ["--val-episodes", args.val_episodes]
    optimizer = {"lr": args.lr, "lr_schedule": args.lr_schedule}
    scorer_cache: list[PathScores] = []

    def scorer() -> PathScores:
        if not scorer_cache:
            scorer_cache.append(PathScores(args.data_dir, "val_unseen", args.val_episodes))
        return scorer_cache[0]

    finish_agent = make_finish_agent(args, scorer)
    cfg = w / "cfg"
    base = w / "stage1_s0"
    stage1 = Task("stage1_s0", base, res / "stage1_s0.json", cli(
        "train-agent", *data, "--out", str(base), "--config", str(write_json(cfg / "stage1_s0.json", {
            "eval_every": args.base_iters, "log_every": 10, "rl_weight": args.rl_weight,
            "use_translator": False, "seed": 0, "checkpoint_every": args.base_iters})),
        "--iters", str(args.base_iters)), finish_stage1, producer=True)
    tasks = [stage1]
    rows = [r for r in ROWS if r in args.rows]
    translators: dict[str, Task] = {}
    for seed in args.seeds:
        seed_rows = [r for r in rows if seed in row_seeds(args, r)]
        if not args.shared_translators:
            translators = {}
        for kind in sorted({ROWS[r]["translator"] for r in seed_rows if ROWS[r]} - set(translators)):
            name = f"translator_{kind}_s{seed}"
            tcfg = write_json(cfg / f"{name}.json", {
                **TRANSLATORS[kind], "seed": seed, "eval_every": args.translator_eval_every,
                "generator_input": "attended", "checkpoint_every": args.translator_steps})
            translators[kind] = Task(name, w / name, res / f"{name}.json", cli(
                "train-translator", "--data", args.syfis, "--features", args.features, "--preset", "small",
                "--config", str(tcfg), "--steps", str(args.translator_steps), "--out", str(w / name),
                "--text-encoder", str(base / "latest.pt"), "--val-split", "val_seen", "--threads", "1",
                "--no-curve"), finish_translator, checkpoint="checkpoint.pt", needs=[stage1],
                producer=True)
            tasks.append(translators[kind])
        for row in seed_rows:
            spec = ROWS[row]
            name = f"{row}_s{seed}"
            over = {**optimizer, "eval_every": args.eval_every, "eval_predictions": True, "log_every": 10,
                    "rl_weight": args.rl_weight, "seed": seed, "checkpoint_every": args.iters}
            extra: list[str] = []
            needs = [stage1]
            if spec is None:
                over["use_translator"] = False
            else:
                over |= {k: v for k, v in spec.items() if k != "translator"}
                tr = translators[spec["translator"]]
                extra = ["--translator", str(tr.run_dir / "checkpoint.pt")]
                needs.append(tr)
            acfg = write_json(cfg / f"{name}.json", over)
            tasks.append(Task(name, w / name, res / f"{name}.json", cli(
                "train-agent", *data, "--out", str(w / name), "--config", str(acfg),
                "--iters", str(args.iters),
                "--pretrained", str(base / "latest.pt"), "--strict-pretrained", *extra), finish_agent,
                needs=needs))
    return sorted(tasks, key=lambda t: t.name.rsplit("_s", 1)[0] in TABLE4)  # stable: plan order kept


def cmd_run(args: argparse.Namespace) -> None:
    global ACCEPT_RETRAINED
    ACCEPT_RETRAINED = args.accept_retrained
    w, res = Path(args.work), Path(args.results)
    w.mkdir(parents=True, exist_ok=True)
    args.val_episodes = (str(first_instructions(args.data_dir, w / "val_unseen_first.json"))
                         if args.one_instruction_per_path else None)
    settings = {k: v for k, v in vars(args).items()
                if k not in ("cmd", "work", "jobs", "func", "results", "accept_retrained")}
    plan_file = res / "plan.json"
    fixed = ("base_iters", "one_instruction_per_path", "translator_steps", "shared_translators", "iters",
             "eval_every", "rl_weight", "score_last", "lr", "lr_schedule", "data_dir")
    previous = json.loads(plan_file.read_text())["args"] if plan_file.exists() else None
    if previous and any(previous.get(k) != settings[k] for k in fixed):
        raise SystemExit(f"{plan_file}: these results were planned with other settings "
                         f"({ {k: previous.get(k) for k in fixed} }); pass another --results")
    if previous:  # more seeds or rows may be added; planned ones are kept
        args.seeds = sorted(set(args.seeds) | set(previous["seeds"]))
        args.table4_seeds = sorted(set(args.table4_seeds) | set(previous["table4_seeds"]))
        args.rows = [r for r in ROWS if r in set(args.rows) | set(previous["rows"])]
        settings |= {k: getattr(args, k) for k in ("seeds", "table4_seeds", "rows")}
    tasks = plan(args)
    write_json(plan_file, {"args": {**settings, "val_episodes": "WORK/val_unseen_first.json"
                                    if args.val_episodes else None},
                           "commands": [t.shown() for t in tasks]})

    def log(msg: str) -> None:
        print(time.strftime("%H:%M:%S"), msg, flush=True)

    run_all(tasks, args.jobs, log)
    log("all done")


def summarize(res: Path, resamples: int = 2000) -> dict:
    """Rows, paired comparisons (t and path bootstrap) and the two pre-registered checks, from the result
    files alone (no checkpoint needed)."""
    planned = json.loads((res / "plan.json").read_text())
    a = planned["args"]
    last = a["score_last"]
    runs: dict[str, dict[int, dict]] = {}
    for name in ["stage 1", *[r for r in ROWS if r in a["rows"]]]:
        slug = "stage1" if name == "stage 1" else name
        for seed in [0] if name == "stage 1" else row_seeds(argparse.Namespace(**a), name):
            f = res / f"{slug}_s{seed}.json"
            if not f.exists():
                continue
            r = json.loads(f.read_text())
            evals = [{"iter": e["iter"], "SR": 100 * e["SR"], "SPL": 100 * e["SPL"]} for e in r["evals"]]
            scored = evals[-last:]
            runs.setdefault(name, {})[seed] = {
                "evals": evals, "scored_iters": [e["iter"] for e in scored],
                "score": {m: float(np.mean([e[m] for e in scored])) for m in ("SR", "SPL")},
                "previous_window_SR": float(np.mean([e["SR"] for e in evals[-2 * last:-last]]))
                if len(evals) >= 2 * last else None,
                "episodes": int(r["evals"][-1]["episodes"]), "cpu_s": r["cpu_s"], "wall_s": r["wall_s"],
                **({"held_out_ss": r["held_out_ss"]} if "held_out_ss" in r else {}),
                "_sums": r.get("path_sums")}
    comparisons = {}
    for label, (x, y) in COMPARISONS.items():
        if x not in runs or y not in runs:
            continue
        seeds = sorted(set(runs[x]) & set(runs[y]))
        comp = {"seeds": seeds}
        for m in ("SR", "SPL"):
            comp[m] = paired([runs[x][s]["score"][m] - runs[y][s]["score"][m] for s in seeds])
        if seeds:
            # resample the held-out paths (seeds fixed): the test set's share of the uncertainty
            count = np.array(runs[x][seeds[0]]["_sums"]["count"], dtype=float)
            rng = np.random.default_rng(0)
            weights = rng.multinomial(len(count), np.full(len(count), 1 / len(count)), size=resamples)
            denom = weights @ count
            for m in ("SR", "SPL"):
                diff = np.mean([weights @ (np.array(runs[x][s]["_sums"][m])
                                           - np.array(runs[y][s]["_sums"][m]))
                                for s in seeds], axis=0)
                lo, hi = np.percentile(100 * diff / denom, [2.5, 97.5])
                comp[m]["bootstrap_paths"] = {"interval": [float(lo), float(hi)], "resamples": resamples,
                                              "paths": len(count)}
        comparisons[label] = comp
    for per_seed in runs.values():
        for r in per_seed.values():
            r.pop("_sums")
    rows_out = {}
    for name, per_seed in runs.items():
        scores = {m: [r["score"][m] for r in per_seed.values()] for m in ("SR", "SPL")}
        rows_out[name] = {"seeds": sorted(per_seed), **{m: {
            "mean": float(np.mean(v)), "se": float(np.std(v, ddof=1) / math.sqrt(len(v))) if len(v) > 1
            else float("nan")} for m, v in scores.items()}, "runs": {str(s): r for s, r in per_seed.items()}}
    pre = {}
    for kind in TRANSLATORS:
        for seed in a["seeds"]:
            f = res / f"translator_{kind}_s{seed}.json"
            if f.exists():
                t = json.loads(f.read_text())
                pre.setdefault(kind, {})[str(seed)] = {
                    "cpu_s": t["cpu_s"], "wall_s": t["wall_s"],
                    "train_sig": [[r["step"], r["sig"]] for r in t["train_curve"]],
                    "val_seen_sig": [[e["step"], e.get("sig")] for e in t["evals"]]}
    return {"args": a, "commands": planned["commands"], "rows": rows_out, "translator_pretraining": pre,
            "comparisons": comparisons, "checks": checks(rows_out)}


def checks(rows: dict) -> dict:
    """The two pre-registered checks (docs/agent.md, "Ablation v3")."""
    out = {}
    base = rows.get("baseline", {}).get("runs", {})
    pairs = [(r["score"]["SR"], r["previous_window_SR"]) for r in base.values()
             if r["previous_window_SR"] is not None]
    if pairs:
        diff = float(np.mean([x - y for x, y in pairs]))
        out["baseline_levelled"] = {
            "rule": f"baseline's mean SR over its last two scoring windows differ by < {LEVELLED_SR:g}",
            "last_window": float(np.mean([x for x, _ in pairs])),
            "previous_window": float(np.mean([y for _, y in pairs])), "difference": diff,
            "seeds": len(pairs), "passed": abs(diff) < LEVELLED_SR}
    ss = [r["held_out_ss"] for r in rows.get("full", {}).get("runs", {}).values() if "held_out_ss" in r]
    if ss:
        mean = float(np.mean([s["ss"] for s in ss]))
        out["full_ss_below_lookup"] = {
            "rule": f"the full row's held-out SS (val_seen) is below the position x progress lookup "
                    f"({LOOKUP_SS})", "ss_mean": mean, "ss_per_seed": [s["ss"] for s in ss],
            "prior_mean": float(np.mean([s["ss_prior"] for s in ss])), "passed": mean < LOOKUP_SS}
    return out


def decide_v3(comparisons: dict, checks_: dict, wanted_n: int) -> tuple[str, str]:
    """The v2 rule on SR, applied only when check 1 holds (the baseline has levelled off)."""
    level = checks_.get("baseline_levelled")
    if level is None:
        return "inconclusive", "no baseline run has two scoring windows yet"
    if not level["passed"]:
        return "inconclusive", (f"check 1 failed: the baseline's last two scoring windows differ by "
                                f"{level['difference']:+.2f} SR (not < {LEVELLED_SR:g}): not at convergence")
    decision, reason = decide(comparisons, wanted_n)
    ss = checks_.get("full_ss_below_lookup")
    if ss is not None and not ss["passed"]:
        reason += (f"; check 2 failed: the full row's held-out SS {ss['ss_mean']:.3f} is not below the "
                   f"lookup's {LOOKUP_SS}, so its split head is not the paper's SS at work")
    return decision, reason


V2_RETIRED_WHY = (
    "ablation v2 (issue 18) was retired by issue 26: nothing in it had finished training — 80 fine-tuning "
    "iterations while the same baseline climbs ~10 SR further by 200-600, translators pre-trained 200 steps "
    "(0.43 epoch, SIG still falling), and the translator's LSTM read the agent's X without the [CLS] state "
    "it always read first in pre-training (fixed in issue 26). Its arithmetic, pre-registration and "
    "reproduction held; its 'refuted' decides nothing about VLN-Trans at convergence")


def retired_results(out: Path) -> dict | None:
    """The results an earlier version of this file held, kept under ``retired`` (newest first)."""
    if not out.exists():
        return None
    old = json.loads(out.read_text())
    if old.get("version") == 3:
        return old.get("retired")
    v1 = old.pop("retired", None)
    return {"v2": {"why": V2_RETIRED_WHY, "result": old}, "v1": v1}


def cmd_report(args: argparse.Namespace) -> None:
    res = Path(args.results)
    result = summarize(res)
    decision, reason = decide_v3(result["comparisons"], result["checks"], len(result["args"]["seeds"]))
    out = Path(args.out)
    doc = {
        "version": 3,
        "what": "Ablation v3 (issue 26, pre-registered in docs/agent.md): baseline vs VLN-Trans (full) vs a "
                "blind-vision translator, + the paper's Table-4 rows 1-2 (frozen translator); a run's "
                f"score = mean SR / SPL (%) of its last {result['args']['score_last']} evaluations on the "
                "held-out houses; paired differences over seeds with a t-interval (n - 1 df) and a bootstrap "
                "over held-out paths; every evaluation of every run is kept (rows.*.runs.*.evals)",
        "decision": decision,
        "decision_reason": reason,
        "rule": "check 1 (baseline levelled) must hold, else inconclusive; then confirmed: full - baseline "
                "and full - blind SR both > 2 SE; refuted: the 95 % t-interval of full - baseline SR lies "
                "below +2; otherwise inconclusive. Check 2 (full row's held-out SS below the lookup) is "
                "reported with it",
        "machine": "shared 2-core CPU, 1 torch thread per run, one run at a time under nice: cpu_s (user + "
                   "sys of the run's process) is the figure to compare, wall seconds are loaded-machine "
                   "timings",
        "results_folder": str(res.relative_to(RESULTS.parent.parent)) if res.is_relative_to(
            RESULTS.parent.parent) else str(res),
        **result,
        "retired": retired_results(out),
    }
    write_json(out, doc)
    _plot(doc, out.with_suffix(".png"))
    print(f"decision: {decision} — {reason}")
    for name, r in result["rows"].items():
        print(f"{name:14s} SR {r['SR']['mean']:5.1f} ± {r['SR']['se']:4.1f}  SPL {r['SPL']['mean']:5.1f} ± "
              f"{r['SPL']['se']:4.1f}  seeds {r['seeds']}")
    for label, c in result["comparisons"].items():
        s = c["SR"]
        print(f"{label:24s} SR {s['mean']:+.2f} ± {s['se']:.2f} (n {s['n']}) t95 [{s['interval'][0]:+.2f}, "
              f"{s['interval'][1]:+.2f}] boot {s.get('bootstrap_paths', {}).get('interval')}")


COLORS = {"stage 1": "tab:gray", "baseline": "tab:blue", "full": "tab:red", "blind": "tab:green",
          "frozen_sig": "tab:purple", "frozen_sigdsl": "tab:brown"}


def _plot(doc: dict, path: Path) -> None:
    """Every evaluation of every run (0-100 SR), the translators' pre-training SIG curves, and the paired
    differences with their t-intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(18, 5), gridspec_kw={"width_ratios": [1.4, 1, 1]})
    ax = axes[0]
    base = doc["args"]["base_iters"]
    for name, row in doc["rows"].items():
        start = 0 if name == "stage 1" else base  # every row continues stage 1
        for k, (_seed, run) in enumerate(sorted(row["runs"].items())):
            ax.plot([start + e["iter"] for e in run["evals"]], [e["SR"] for e in run["evals"]],
                    color=COLORS.get(name, "k"), alpha=0.45, lw=1, marker=".",
                    label=name if k == 0 else None)
    ax.set_ylim(0, 100)
    ax.set_xlim(0, base + doc["args"]["iters"])
    ax.set_xlabel(f"iteration from scratch (stage 1: 0-{base}; every row continues it)")
    ax.set_ylabel("held-out SR %")
    ax.set_title("every evaluation of every run")
    ax = axes[1]
    for kind, per_seed in doc["translator_pretraining"].items():
        for k, (_seed, t) in enumerate(sorted(per_seed.items())):
            steps, sig = zip(*t["train_sig"], strict=True) if t["train_sig"] else ((), ())
            ax.plot(steps, sig, lw=0.8, alpha=0.5, color=f"C{list(TRANSLATORS).index(kind)}",
                    label=f"{kind} (train)" if k == 0 else None)
            val = [(s, v) for s, v in t["val_seen_sig"] if v is not None]
            if val:
                ax.plot(*zip(*val, strict=True), marker="o", ls="--",
                        color=f"C{list(TRANSLATORS).index(kind)}",
                        label=f"{kind} (val_seen)" if k == 0 else None)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("pre-training step")
    ax.set_ylabel("SIG (nats / token)")
    ax.set_title("translator pre-training")
    ax = axes[2]
    labels = []
    for label, comp in doc["comparisons"].items():
        y = len(labels)
        labels.append(label)
        for j, (m, off) in enumerate((("SR", -0.15), ("SPL", 0.15))):
            c = comp[m]
            color = ("tab:red", "tab:orange")[j]
            ax.scatter(c["per_seed"], [y + off] * len(c["per_seed"]), s=10, color=color, alpha=0.5)
            if c["n"] > 1:
                ax.errorbar([c["mean"]], [y + off], xerr=[[c["mean"] - c["interval"][0]],
                                                          [c["interval"][1] - c["mean"]]],
                            fmt="o", color=color, capsize=3, label=f"{m}: mean, 95 % t-interval" if y == 0
                            else None)
    ax.axvline(0, color="k", lw=0.8)
    ax.axvline(PAPER_SMALLEST_GAIN, color="gray", ls="--", lw=0.8, label="+2 SR (paper's smallest gain)")
    ax.set_yticks(range(len(labels)), labels, fontsize=8)
    ax.set_xlabel("paired difference (points), dots: seeds")
    ax.set_title(f"paired differences; decision: {doc['decision']}")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main() -> None:
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run (or continue) the protocol; the defaults are protocol v3")
    r.add_argument("--work", required=True, help="checkpoints and logs (not committed)")
    r.add_argument("--results", default=str(V3), help="one result file per finished run (committed)")
    r.add_argument("--data-dir", required=True, help="the world (with features)")
    r.add_argument("--syfis", required=True, help="SyFiS build of it (train and val_seen splits)")
    r.add_argument("--features", default=None)
    r.add_argument("--seeds", type=int, nargs="+", default=list(range(8)))
    r.add_argument("--table4-seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    r.add_argument("--base-iters", type=int, default=300)
    r.add_argument("--one-instruction-per-path", action=argparse.BooleanOptionalAction, default=True,
                   help="evaluate on each held-out path's first instruction (a file in --work)")
    r.add_argument("--translator-steps", type=int, default=3000)
    r.add_argument("--shared-translators", action=argparse.BooleanOptionalAction, default=True,
                   help="one pre-trained translator per kind (the first seed's) for every seed, as one "
                        "stage-1 model is every seed's start; seeds then vary fine-tuning")
    r.add_argument("--translator-eval-every", type=int, default=250)
    r.add_argument("--iters", type=int, default=600, help="further iterations of every row")
    r.add_argument("--eval-every", type=int, default=50)
    r.add_argument("--score-last", type=int, default=3, help="evaluations a run is scored on")
    r.add_argument("--lr", type=float, default=5e-4)
    r.add_argument("--lr-schedule", default="linear", choices=["linear", "constant"])
    r.add_argument("--rl-weight", type=float, default=0.0, help="0: imitation only")
    r.add_argument("--split-check", action=argparse.BooleanOptionalAction, default=True,
                   help="measure each translator row's held-out SS at its end (check 2)")
    r.add_argument("--accept-retrained", action="store_true",
                   help="continue when a re-trained stage 1 / translator differs from the recorded one")
    r.add_argument("--jobs", type=int, default=1)
    r.add_argument("--rows", nargs="+", default=list(ROWS), choices=list(ROWS))
    q = sub.add_parser("report")
    q.add_argument("--results", default=str(V3))
    q.add_argument("--out", default=str(RESULTS / "agent_ablation.json"))
    args = p.parse_args()
    if args.cmd == "run":
        if args.features is None:
            args.features = str(Path(args.data_dir) / "features" / "sample_features.h5")
        cmd_run(args)
    else:
        cmd_report(args)


if __name__ == "__main__":
    main()
