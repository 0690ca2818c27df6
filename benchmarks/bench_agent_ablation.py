"""Ablation v2 (issue 18): does the translator help a navigation agent? Pre-registered in docs/agent.md.

Per seed (docs/agent.md, "Ablation v2" — the protocol, written and committed before the runs):
(1) a baseline Recurrent VLN-BERT from scratch (stage 1); (2) two translators pre-trained with SIG + DSL
on the world's SyFiS train split, reading that baseline's frozen language branch: one seeing the views,
one blind (``blind_vision``: same capacity, visual features zeroed, angles kept); (3) from the stage-1
weights every row trains the same further iterations, evaluated every ``--eval-every``:

- ``baseline``: no translator (the control with the same initialisation and budget);
- ``full``: VLN-Trans — the seeing translator, fine-tuned with SIG + SS (β2 = 1; SS as ``SPLIT``);
- ``blind``: the same with the blind translator (capacity without grounding);
- ``frozen`` (optional, ``--rows``): the seeing translator kept fixed, SS only (β2 = 0).

A run's score is the mean SR and SPL of its last ``--score-last`` evaluations on the held-out houses;
rows are compared by paired differences over seeds (t-interval, n − 1 df) and by a bootstrap over the
held-out paths. Runs go through the real CLI at normal priority, ``--threads 1``, at most ``--jobs`` at
once; every run's result (its folder, a ``.done`` file with wall and CPU seconds) is written as it
completes, so an interrupted or extended driver (more seeds) redoes nothing::

    python benchmarks/bench_agent_ablation.py run --work $WORK/ablation --data-dir sw --syfis syfis-sw
    python benchmarks/bench_agent_ablation.py report --work $WORK/ablation
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"

# translator pre-training per kind: both SIG + DSL; "blind" zeroes the visual features
TRANSLATORS = {"seeing": {"alpha_dsl": 1.0}, "blind": {"alpha_dsl": 1.0, "blind_vision": True}}
# SS as docs/agent.md "SS" measured it to learn in a short run: the split head reads the agent's state,
# at 10 x the learning rate, with β3 = 1 (departures from the paper's 0.1, stated in the protocol)
SPLIT = dict(split_reads_state=True, split_lr_scale=10.0, ss_weight=1.0)
ROWS: dict[str, dict | None] = {
    "baseline": None,
    "full": dict(translator="seeing", freeze_translator=False, sig_weight=1.0, **SPLIT),
    "blind": dict(translator="blind", freeze_translator=False, sig_weight=1.0, **SPLIT),
    "frozen": dict(translator="seeing", freeze_translator=True, sig_weight=0.0, **SPLIT),
}
COMPARISONS = {"full - baseline": ("full", "baseline"), "full - blind": ("full", "blind"),
               "blind - baseline": ("blind", "baseline"), "frozen - baseline": ("frozen", "baseline")}
PAPER_SMALLEST_GAIN = 2.0  # SR points: the refutation threshold of the decision rule
# two-sided 95 % Student t quantiles t_0.975(df), df = 1 … 30 (standard tables); beyond, the normal's
T95 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
       2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
       2.045, 2.042]


def cli(*args: str) -> list[str]:
    # normal priority: the issue-18 ablation runs are the ones the shared machine makes room for
    return [sys.executable, "-m", "syfis.cli.app", *args]


def write_json(path: Path, obj: dict) -> Path:
    from syfis.io.jsonio import dumps_finite

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(dumps_finite(obj, indent=1) + "\n")
    os.replace(tmp, path)
    return path


# --- running ----------------------------------------------------------------------------------------


def _run(cmd: list[str], out: Path) -> tuple[int, float, float]:
    """(exit status, wall s, CPU s of the child: user + sys) of one command."""
    t0 = time.time()
    with open(out, "w") as fh:
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT,
                                env={**os.environ, "OMP_NUM_THREADS": "1"})
        _, status, usage = os.wait4(proc.pid, 0)
    return os.waitstatus_to_exitcode(status), time.time() - t0, usage.ru_utime + usage.ru_stime


def run_all(tasks: list[tuple[Path, list[str], list[Path]]], jobs: int, log) -> None:
    """Run (done-marker, command, markers it needs) tasks, ``jobs`` at a time, each as soon as what it
    needs is done, in list order otherwise; a task whose marker exists is skipped (resume). A failed task
    writes ``.failed`` and its dependants are not run."""
    lock = threading.Condition()
    pending = [t for t in tasks if not t[0].exists()]

    def next_task():
        with lock:
            while pending:
                for k, (marker, _, needs) in enumerate(pending):
                    if any(n.with_suffix(".failed").exists() for n in needs):
                        marker.parent.mkdir(parents=True, exist_ok=True)
                        marker.with_suffix(".failed").write_text("an input failed\n")
                        pending.pop(k)
                        break
                    if all(n.exists() for n in needs):
                        return pending.pop(k)
                else:
                    lock.wait(timeout=10)
            return None

    def worker():
        while (task := next_task()) is not None:
            marker, cmd, _ = task
            run_dir = marker.with_suffix("")
            if run_dir.exists():  # an interrupted earlier attempt: start the run afresh
                import shutil

                shutil.rmtree(run_dir)
            marker.parent.mkdir(parents=True, exist_ok=True)
            rc, wall, cpu = _run(cmd, marker.with_suffix(".out"))
            log(f"rc {rc} in {wall:.0f} s wall, {cpu:.0f} s CPU: {run_dir.name}")
            record = {"rc": rc, "wall_s": round(wall, 1), "cpu_s": round(cpu, 1), "command": cmd[2:]}
            write_json(marker if rc == 0 else marker.with_suffix(".failed"), record)
            with lock:
                lock.notify_all()

    threads = [threading.Thread(target=worker) for _ in range(jobs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()


def plan(args: argparse.Namespace) -> list[tuple[Path, list[str], list[Path]]]:
    """Every task, seed by seed (so that finished seeds accumulate when the budget runs out)."""
    w = Path(args.work)
    data = ["--data-dir", args.data_dir, "--threads", "1"]
    rows = [r for r in ROWS if r in args.rows]
    kinds = sorted({ROWS[r]["translator"] for r in rows if ROWS[r]})
    # The runs of benchmarks/results/agent_ablation.json used the small preset's optimizer as it was then
    # (constant lr 5e-4); the preset has since moved to lr 1e-3 decayed linearly (the quick run's tuning),
    # so the driver pins the old one: the same command reproduces the recorded runs.
    optimizer = {"lr": 5e-4, "lr_schedule": "constant"}
    agent_common = {"eval_every": args.eval_every, "eval_predictions": True, "log_every": 10,
                    "rl_weight": args.rl_weight, **optimizer}
    tasks = []
    if args.val_episodes:
        data += ["--val-episodes", args.val_episodes]

    def stage1(seed: int) -> Path:
        base = w / f"stage1_s{seed}"
        cfg = write_json(w / "cfg" / f"stage1_s{seed}.json",
                         {"eval_every": args.base_eval_every, "log_every": 10, "rl_weight": args.rl_weight,
                          "use_translator": False, "seed": seed, "checkpoint_every": args.base_iters,
                          **optimizer})
        tasks.append((base.with_suffix(".done"), cli("train-agent", *data, "--out", str(base), "--config",
                                                     str(cfg), "--iters", str(args.base_iters)), []))
        return base

    # --shared-stage1: one stage-1 model (seed 0) is every seed's starting point, as PREVALENT is every
    # row's in the paper; seeds then vary translator pre-training and fine-tuning
    shared = stage1(0) if args.shared_stage1 else None
    for seed in args.seeds:
        base = shared if shared is not None else stage1(seed)
        for kind in kinds:
            tr = w / f"translator_{kind}_s{seed}"
            tcfg = write_json(w / "cfg" / f"translator_{kind}_s{seed}.json",
                              {**TRANSLATORS[kind], "seed": seed, "eval_every": 0,
                               "generator_input": "attended", "checkpoint_every": args.translator_steps})
            tasks.append((tr.with_suffix(".done"), cli(
                "train-translator", "--data", args.syfis, "--features", args.features, "--preset", "small",
                "--config", str(tcfg), "--steps", str(args.translator_steps), "--out", str(tr),
                "--text-encoder", str(base / "latest.pt"), "--threads", "1"), [base.with_suffix(".done")]))
        for name in rows:
            row = ROWS[name]
            out = w / f"{name}_s{seed}"
            over = {**agent_common, "seed": seed, "checkpoint_every": args.iters}
            extra: list[str] = []
            needs = [base.with_suffix(".done")]
            if row is not None:
                over |= {k: v for k, v in row.items() if k != "translator"}
                tr = w / f"translator_{row['translator']}_s{seed}"
                extra = ["--translator", str(tr / "checkpoint.pt")]
                needs.append(tr.with_suffix(".done"))
            else:
                over["use_translator"] = False
            acfg = write_json(w / "cfg" / f"{name}_s{seed}.json", over)
            tasks.append((out.with_suffix(".done"), cli(
                "train-agent", *data, "--out", str(out), "--config", str(acfg), "--iters", str(args.iters),
                "--pretrained", str(base / "latest.pt"), "--strict-pretrained", *extra), needs))
    return tasks


def first_instructions(data_dir: str, out: Path) -> Path:
    """val_unseen with each path's first instruction only: every held-out path, a third of the evaluation
    cost (the path bootstrap resamples paths, so more paths matter more than more instructions per path)."""
    from syfis.data.datadir import DataDir

    records = json.loads(DataDir.open(data_dir).episodes_file("r2r", "val_unseen").read_text())
    return write_json(out, [{**r, "instructions": r["instructions"][:1]} for r in records])


def cmd_run(args: argparse.Namespace) -> None:
    w = Path(args.work)
    w.mkdir(parents=True, exist_ok=True)
    args.val_episodes = (str(first_instructions(args.data_dir, w / "val_unseen_first.json"))
                         if args.one_instruction_per_path else None)
    tasks = plan(args)
    plan_file = w / "plan.json"
    previous = json.loads(plan_file.read_text())["args"] if plan_file.exists() else None
    fixed = ("base_iters", "base_eval_every", "shared_stage1", "one_instruction_per_path", "translator_steps",
             "iters", "eval_every", "rl_weight", "score_last", "data_dir")
    if previous and any(previous.get(k) != vars(args)[k] for k in fixed):
        raise SystemExit(f"{plan_file}: this work folder was planned with other settings "
                         f"({ {k: previous.get(k) for k in fixed} }); use another --work")
    seeds = sorted(set(args.seeds) | set(previous["seeds"] if previous else []))
    write_json(plan_file, {"args": {**vars(args), "seeds": seeds}, "commands": [
        " ".join(["python", *c[1:]]) for _, c, _ in tasks]})

    def log(msg: str) -> None:
        print(time.strftime("%H:%M:%S"), msg, flush=True)

    run_all(tasks, args.jobs, log)
    log("all done")


# --- report -----------------------------------------------------------------------------------------


def read_evals(run: Path) -> list[dict]:
    out = []
    for line in (run / "log.jsonl").read_text().splitlines():
        rec = json.loads(line)
        if "eval" in rec:
            out.append(rec["eval"])
    return out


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


def summarize(w: Path, with_bootstrap: bool = True, resamples: int = 2000) -> dict:
    planned = json.loads((w / "plan.json").read_text())
    a = planned["args"]
    last = a["score_last"]
    runs: dict[str, dict[int, dict]] = {}
    for name in ["stage 1", *[r for r in ROWS if r in a["rows"]]]:
        slug = "stage1" if name == "stage 1" else name
        for seed in ([0] if name == "stage 1" and a.get("shared_stage1") else a["seeds"]):
            run = w / f"{slug}_s{seed}"
            done = run.with_suffix(".done")
            if not done.exists():
                continue
            cost = json.loads(done.read_text())
            evals = read_evals(run)
            scored = evals[-last:]
            runs.setdefault(name, {})[seed] = {
                "evals": [{"iter": e["iter"], "SR": 100 * e["SR"], "SPL": 100 * e["SPL"]} for e in evals],
                "score": {"SR": float(np.mean([100 * e["SR"] for e in scored])),
                          "SPL": float(np.mean([100 * e["SPL"] for e in scored]))},
                "scored_iters": [e["iter"] for e in scored],
                "episodes": int(evals[-1]["episodes"]), "cpu_s": cost["cpu_s"], "wall_s": cost["wall_s"],
            }
    pre = {}
    for kind in TRANSLATORS:
        for seed in a["seeds"]:
            done = w / f"translator_{kind}_s{seed}.done"
            if done.exists():
                c = json.loads(done.read_text())
                pre.setdefault(kind, {})[seed] = {"cpu_s": c["cpu_s"], "wall_s": c["wall_s"]}
    comparisons = {}
    scorer = PathScores(a["data_dir"], "val_unseen", a.get("val_episodes")) if with_bootstrap else None
    path_sums: dict[tuple[str, int], np.ndarray] = {}

    def sums(row: str, seed: int) -> np.ndarray:
        if (row, seed) not in path_sums:
            run = w / f"{row}_s{seed}"
            files = [run / "predictions" / f"val_unseen_{i}.json" for i in runs[row][seed]["scored_iters"]]
            path_sums[(row, seed)] = scorer.sums(files)
        return path_sums[(row, seed)]

    for label, (x, y) in COMPARISONS.items():
        if x not in runs or y not in runs:
            continue
        seeds = sorted(set(runs[x]) & set(runs[y]))
        comp = {"seeds": seeds}
        for m in ("SR", "SPL"):
            comp[m] = paired([runs[x][s]["score"][m] - runs[y][s]["score"][m] for s in seeds])
        if scorer is not None and seeds:
            # resample the held-out paths (seeds fixed): the test set's share of the uncertainty
            rng = np.random.default_rng(0)
            weights = rng.multinomial(len(scorer.paths), np.full(len(scorer.paths), 1 / len(scorer.paths)),
                                      size=resamples)  # (R, P)
            denom = weights @ scorer.count  # (R,)
            diff = np.mean([(weights @ (sums(x, s) - sums(y, s)).T) for s in seeds], axis=0)  # (R, 2)
            diff = 100 * diff / denom[:, None]
            for j, m in enumerate(("SR", "SPL")):
                lo, hi = np.percentile(diff[:, j], [2.5, 97.5])
                comp[m]["bootstrap_paths"] = {"interval": [float(lo), float(hi)], "resamples": resamples,
                                              "paths": len(scorer.paths)}
        comparisons[label] = comp
    rows_out = {}
    for name, per_seed in runs.items():
        scores = {m: [r["score"][m] for r in per_seed.values()] for m in ("SR", "SPL")}
        rows_out[name] = {
            "seeds": sorted(per_seed),
            **{m: {"mean": float(np.mean(v)),
                   "se": float(np.std(v, ddof=1) / math.sqrt(len(v))) if len(v) > 1 else float("nan")}
               for m, v in scores.items()},
            "runs": {str(s): r for s, r in per_seed.items()},
        }
    return {"args": a, "commands": planned["commands"], "rows": rows_out, "translator_pretraining": pre,
            "comparisons": comparisons}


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


def cmd_report(args: argparse.Namespace) -> None:
    w = Path(args.work)
    result = summarize(w)
    decision, reason = decide(result["comparisons"], len(result["args"]["seeds"]))
    follow_ups = {}
    for item in args.follow_up:
        label, _, folder = item.partition("=")
        follow_ups[label] = summarize(Path(folder))
    retired = json.loads(args.retired.read_text()) if args.retired else None
    out = Path(args.out) if args.out else RESULTS / "agent_ablation.json"
    if retired is None and out.exists():
        old = json.loads(out.read_text())
        retired = old.get("retired") if "decision" in old else old
    doc = {
        "what": "Ablation v2 (issue 18, pre-registered in docs/agent.md): baseline vs VLN-Trans (full) vs a "
                "blind-vision translator; a run's score = mean SR / SPL (%) of its last "
                f"{result['args']['score_last']} evaluations on the held-out houses (val_unseen); paired "
                "differences over seeds with a t-interval (n - 1 df) and a bootstrap over held-out paths",
        "decision": decision,
        "decision_reason": reason,
        "rule": "confirmed: full - baseline and full - blind SR both > 2 SE; refuted: the 95 % t-interval of "
                "full - baseline SR lies below +2; otherwise inconclusive",
        "machine": "shared 2-core CPU, 1 torch thread per run, 2 runs at once, normal priority among other "
                   "engineers' niced jobs: wall seconds are loaded-machine timings, cpu_s (user + sys of the "
                   "run's process) is the figure to compare",
        **result,
        "follow_ups": follow_ups,
        "retired": {"why": "ablation v1 (issue 11): the translator's X~' was the bare context (no text "
                           "state: SS could not learn), 3 seeds, one final checkpoint; superseded by v2",
                    "result": retired} if retired else None,
    }
    # no machine paths in the recorded result: the work folder's parent is $WORK
    doc = json.loads(json.dumps(doc).replace(str(w.resolve().parent), "$WORK"))
    write_json(out, doc)
    _plot(doc, out.with_suffix(".png"))
    print(f"decision: {decision} — {reason}")
    for name, r in result["rows"].items():
        print(f"{name:10s} SR {r['SR']['mean']:5.1f} ± {r['SR']['se']:4.1f}  SPL {r['SPL']['mean']:5.1f} ± "
              f"{r['SPL']['se']:4.1f}  seeds {r['seeds']}")
    for label, c in result["comparisons"].items():
        s = c["SR"]
        print(f"{label:18s} SR {s['mean']:+.2f} ± {s['se']:.2f} (n {s['n']}) t95 [{s['interval'][0]:+.2f}, "
              f"{s['interval'][1]:+.2f}] boot {s.get('bootstrap_paths', {}).get('interval')}")


COLORS = {"stage 1": "tab:gray", "baseline": "tab:blue", "full": "tab:red", "blind": "tab:green",
          "frozen": "tab:purple"}


def _plot(doc: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(17, 5), gridspec_kw={"width_ratios": [1, 1.3, 1]})
    sets = [("", doc)] + [(f"{k}: ", v) for k, v in doc["follow_ups"].items()]
    for prefix, d in sets:
        for name, row in d["rows"].items():
            ax = axes[0] if name == "stage 1" else axes[1]
            for k, (_seed, run) in enumerate(sorted(row["runs"].items())):
                its = [e["iter"] for e in run["evals"]]
                ax.plot(its, [e["SR"] for e in run["evals"]], color=COLORS.get(name, "k"), alpha=0.45,
                        lw=1, marker=".", ls="-" if not prefix else ":",
                        label=f"{prefix}{name}" if k == 0 else None)
    axes[0].set_title("stage 1: every evaluation of every seed")
    axes[1].set_title("stage 3 (from stage-1 weights): every evaluation of every run")
    for ax in axes[:2]:
        ax.set_ylim(0, 100)
        ax.set_xlabel("iteration")
        ax.set_ylabel("held-out SR %")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    ax = axes[2]
    labels = []
    for prefix, d in sets:
        for label, comp in d["comparisons"].items():
            y = len(labels)
            labels.append(prefix + label)
            for j, (m, off) in enumerate((("SR", -0.15), ("SPL", 0.15))):
                c = comp[m]
                color = ("tab:red", "tab:orange")[j]
                ax.scatter(c["per_seed"], [y + off] * len(c["per_seed"]), s=10, color=color, alpha=0.5)
                ax.errorbar([c["mean"]], [y + off], xerr=[[c["mean"] - c["interval"][0]],
                                                          [c["interval"][1] - c["mean"]]],
                            fmt="o", color=color, capsize=3, label=f"{m}: mean, 95 % t-interval" if y == 0
                            else None)
    ax.axvline(0, color="k", lw=0.8)
    ax.axvline(PAPER_SMALLEST_GAIN, color="gray", ls="--", lw=0.8, label="+2 SR (paper's smallest gain)")
    ax.set_yticks(range(len(labels)), labels, fontsize=8)
    ax.set_xlabel("paired difference (points), dots: seeds")
    ax.set_title(f"paired differences; decision: {doc['decision']}")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main() -> None:
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--work", required=True)
    r.add_argument("--data-dir", required=True, help="the world (with features)")
    r.add_argument("--syfis", required=True, help="SyFiS build of it (train split)")
    r.add_argument("--features", default=None)
    r.add_argument("--seeds", type=int, nargs="+", default=list(range(8)))
    r.add_argument("--base-iters", type=int, default=300)
    r.add_argument("--base-eval-every", type=int, default=100)
    r.add_argument("--shared-stage1", action="store_true", help="one stage-1 model (seed 0) for every seed")
    r.add_argument("--one-instruction-per-path", action="store_true",
                   help="evaluate on each held-out path's first instruction (a file in --work)")
    r.add_argument("--translator-steps", type=int, default=200)
    r.add_argument("--iters", type=int, default=150, help="further iterations of every row")
    r.add_argument("--eval-every", type=int, default=25)
    r.add_argument("--score-last", type=int, default=3, help="evaluations a run is scored on")
    r.add_argument("--rl-weight", type=float, default=0.0, help="0: imitation only")
    r.add_argument("--jobs", type=int, default=2)
    r.add_argument("--rows", nargs="+", default=["baseline", "full", "blind"], choices=list(ROWS))
    q = sub.add_parser("report")
    q.add_argument("--work", required=True)
    q.add_argument("--out", default=None)
    q.add_argument("--follow-up", nargs="*", default=[], help="LABEL=WORK folders reported alongside")
    q.add_argument("--retired", type=Path, default=None, help="an earlier result JSON kept as retired")
    args = p.parse_args()
    if args.cmd == "run":
        if args.features is None:
            args.features = str(Path(args.data_dir) / "features" / "sample_features.h5")
        cmd_run(args)
    else:
        cmd_report(args)


if __name__ == "__main__":
    main()
