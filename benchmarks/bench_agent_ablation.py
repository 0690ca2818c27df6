"""The VLN-Trans ablation (paper Table 4) on the sample world, several seeds, mean ± standard error.

Recipe per seed (docs/agent.md): (1) a baseline Recurrent VLN-BERT agent, no translator; (2) the
translator pre-trained on SyFiS with the baseline's frozen language branch as text encoder, with SIG
only and with SIG + DSL; (3) from the baseline's weights, every row trains the same number of further
iterations:

- ``baseline``: no translator (the control: same init, same extra iterations);
- ``+T(SIG) frozen``: translator pre-trained with SIG, kept fixed, no SS (β2 = β3 = 0);
- ``+T(SIG+DSL) frozen``: pre-trained with SIG + DSL, fixed, no SS;
- ``+T(SIG+DSL) frozen + SS``: the same, with the SS loss on the split head (β3 = 0.1);
- ``+T(SIG+DSL) fine-tuned + SIG + SS``: the full model (translator trained on, β2 = 1, β3 = 0.1).

Runs go through the real CLI (``python -m syfis.cli.app``) with ``nice`` and ``--threads 1``, at most
``--jobs`` at once. ``run`` trains (resumable: finished runs are skipped), ``report`` writes
``benchmarks/results/agent_ablation.json`` and ``.png``::

    nohup python benchmarks/bench_agent_ablation.py run --work /tmp/ablation --data-dir sw \\
        --syfis syfis-sw > ablation.log 2>&1 &
    python benchmarks/bench_agent_ablation.py report --work /tmp/ablation
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"

ROWS = {
    "baseline": None,
    "+T(SIG) frozen": dict(pre="sig", freeze_translator=True, sig_weight=0.0, ss_weight=0.0),
    "+T(SIG+DSL) frozen": dict(pre="sigdsl", freeze_translator=True, sig_weight=0.0, ss_weight=0.0),
    "+T(SIG+DSL) frozen + SS": dict(pre="sigdsl", freeze_translator=True, sig_weight=0.0, ss_weight=0.1),
    "+T(SIG+DSL) fine-tuned + SIG + SS": dict(pre="sigdsl", freeze_translator=False, sig_weight=1.0,
                                              ss_weight=0.1),
}
SLUG = {name: name.replace("+", "p").replace(" ", "_").replace("(", "").replace(")", "")
        for name in ROWS}


def cli(*args: str) -> list[str]:
    return ["nice", "-n", "10", sys.executable, "-m", "syfis.cli.app", *args]


def write_json(path: Path, obj: dict) -> Path:
    from syfis.jsonio import dumps_finite

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(dumps_finite(obj, indent=1) + "\n")
    return path


def _finished(marker: Path) -> bool:
    """Done, or started by an earlier driver (its log exists): then wait for its final checkpoint."""
    if marker.exists():
        return True
    run = marker.parent
    started = (run / "log.jsonl").exists() or (run / "config.json").exists()
    if not started:
        return False
    agent_run = (run / "log.jsonl").exists() and not (run / "config.json").exists()
    final = "latest.pt" if agent_run else "checkpoint.pt"
    while not (run / final).exists():
        time.sleep(10)
    marker.write_text("started by an earlier driver\n")
    return True


def run_all(tasks: list[tuple[Path, list[str], list[Path]]], jobs: int, log) -> None:
    """Run (done-marker, command, markers it needs) tasks, ``jobs`` at a time, each as soon as what it
    needs is done; a finished one (marker exists) is skipped, so an interrupted driver resumes."""
    import threading

    lock = threading.Condition()
    pending = list(tasks)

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
            marker.parent.mkdir(parents=True, exist_ok=True)
            if not _finished(marker):
                t0 = time.time()
                with open(marker.with_suffix(".out"), "w") as fh:
                    rc = subprocess.call(cmd, stdout=fh, stderr=subprocess.STDOUT,
                                         env={**os.environ, "OMP_NUM_THREADS": "1"})
                log(f"rc {rc} in {time.time() - t0:.0f} s: {' '.join(cmd[3:])}")
                (marker if rc == 0 else marker.with_suffix(".failed")).write_text(f"{time.time() - t0:.1f}\n")
            with lock:
                lock.notify_all()

    threads = [threading.Thread(target=worker) for _ in range(jobs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()


def plan(args: argparse.Namespace) -> dict[str, list[tuple[Path, list[str], list[Path]]]]:
    w = Path(args.work)
    data = ["--data-dir", args.data_dir, "--threads", "1"]
    stages: dict[str, list] = {"baseline": [], "translator": [], "finetune": []}
    for seed in args.seeds:
        base = w / f"base_s{seed}"
        cfg = write_json(w / "cfg" / f"base_s{seed}.json",
                         {"seed": seed, "eval_every": args.eval_every, "checkpoint_every": args.base_iters})
        stages["baseline"].append((base / "DONE", cli("train-agent", *data, "--out", str(base), "--config",
                                                      str(cfg), "--iters", str(args.base_iters)), []))
        wanted = {row["pre"] for name, row in ROWS.items() if row and (not args.rows or name in args.rows)}
        for pre, dsl in (("sig", 0.0), ("sigdsl", 1.0)):
            if pre not in wanted:
                continue
            tr = w / f"tr_{pre}_s{seed}"
            tcfg = write_json(w / "cfg" / f"tr_{pre}_s{seed}.json",
                              {"seed": seed, "alpha_dsl": dsl, "eval_every": 0, "generator_input": "attended",
                               "checkpoint_every": args.translator_steps})
            stages["translator"].append((tr / "DONE", cli(
                "train-translator", "--data", args.syfis, "--features", args.features, "--preset", "small",
                "--config", str(tcfg), "--steps", str(args.translator_steps), "--out", str(tr),
                "--text-encoder", str(base / "latest.pt")), [base / "DONE"]))
        for name, row in ROWS.items():
            if args.rows and name not in args.rows:
                continue
            out = w / f"{SLUG[name]}_s{seed}"
            over = {"seed": seed, "eval_every": args.finetune_eval_every or args.eval_every,
                    "checkpoint_every": args.iters}
            extra: list[str] = []
            needs = [base / "DONE"]
            if row is not None:
                over |= {k: v for k, v in row.items() if k != "pre"}
                tr = w / f"tr_{row['pre']}_s{seed}"
                extra = ["--translator", str(tr / "checkpoint.pt")]
                needs.append(tr / "DONE")
            acfg = write_json(w / "cfg" / f"{SLUG[name]}_s{seed}.json", over)
            stages["finetune"].append((out / "DONE", cli(
                "train-agent", *data, "--out", str(out), "--config", str(acfg), "--iters", str(args.iters),
                "--pretrained", str(base / "latest.pt"), "--strict-pretrained", *extra), needs))
    return stages


def cmd_run(args: argparse.Namespace) -> None:
    w = Path(args.work)
    w.mkdir(parents=True, exist_ok=True)
    stages = plan(args)
    write_json(w / "plan.json", {"args": vars(args), "commands": {
        k: [" ".join(["python", *c[4:]]) for _, c, _ in v] for k, v in stages.items()}})

    def log(msg: str) -> None:
        print(time.strftime("%H:%M:%S"), msg, flush=True)

    # baselines first, then each seed's translators, then the fine-tuning rows as their inputs appear
    run_all([t for v in stages.values() for t in v], args.jobs, log)
    log("all done")


# --- report -----------------------------------------------------------------------------------------


def read_log(path: Path) -> tuple[list[dict], list[dict]]:
    train, evals = [], []
    for line in path.read_text().splitlines():
        rec = json.loads(line)
        if "eval" in rec:
            evals.append(rec["eval"])
        elif "train" in rec:
            train.append(rec["train"])
    return train, evals


def _seconds(run: Path) -> float | None:
    """Wall time of a run: the driver's marker, else the run's own last logged training time."""
    done = run / "DONE"
    try:
        return float(done.read_text())
    except (OSError, ValueError):
        train, _ = read_log(run / "log.jsonl")
        return train[-1]["time"] if train else None


def mean_se(values: list[float]) -> tuple[float, float]:
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, float("nan")
    var = sum((v - mean) ** 2 for v in values) / (n - 1)
    return mean, math.sqrt(var / n)


def summarize(w: Path, reference: dict | None = None) -> tuple[dict, dict, dict]:
    """(rows, SR curves, plan) of one work folder; rows are compared with its own baseline row, or with
    ``reference`` (another folder's baseline) when it has none."""
    planned = json.loads((w / "plan.json").read_text())
    pargs = planned["args"]
    seeds = pargs["seeds"]
    rows: dict[str, dict] = {}
    curves: dict[str, dict[int, list[float]]] = {}
    for name in ["stage 1: baseline from scratch", *ROWS]:
        if pargs.get("rows") and name in ROWS and name not in pargs["rows"]:
            continue
        per_seed = {}
        for seed in seeds:
            run = w / (f"base_s{seed}" if name.startswith("stage 1") else f"{SLUG[name]}_s{seed}")
            if not (run / "latest.pt").is_file():  # written at the end of a run only
                continue
            train, evals = read_log(run / "log.jsonl")
            if not evals:
                continue
            per_seed[seed] = {"final": evals[-1], "curve": [(e["iter"], e["SR"], e["SPL"]) for e in evals],
                              "seconds": _seconds(run),
                              "last_train": train[-1] if train else None}
            for it, sr, _ in per_seed[seed]["curve"]:
                curves.setdefault(name, {}).setdefault(it, []).append(sr)
        if not per_seed:
            continue
        first = next(iter(per_seed.values()))
        summary = {"seeds": sorted(per_seed), "episodes": int(first["final"]["episodes"])}
        for metric in ("SR", "SPL", "NE", "nDTW"):
            values = [r["final"][metric] for r in per_seed.values()]
            m, se = mean_se(values)
            summary[metric] = {"mean": m, "se": se, "per_seed": values}
        summary["runs"] = per_seed
        rows[name] = summary
    base = rows.get("baseline", reference)
    for name, summary in rows.items():
        if base is None or name.startswith("stage 1"):
            continue
        for metric in ("SR", "SPL"):
            d = summary[metric]["mean"] - base[metric]["mean"]
            se = math.sqrt(summary[metric]["se"] ** 2 + base[metric]["se"] ** 2)
            # paired by seed: every row of a seed starts from that seed's baseline weights
            common = [s for s in summary["runs"] if s in base["runs"]]
            paired = [summary["runs"][s]["final"][metric] - base["runs"][s]["final"][metric] for s in common]
            pm, pse = mean_se(paired) if paired else (float("nan"), float("nan"))
            summary[f"{metric}_minus_baseline"] = {"diff": d, "se_unpaired": se, "paired_mean": pm,
                                                   "paired_se": pse, "paired_per_seed": paired}
    return rows, curves, planned


def cmd_report(args: argparse.Namespace) -> None:
    rows, curves, planned = summarize(Path(args.work))
    pargs = planned["args"]
    follow_ups = {}
    for item in args.follow_up:
        label, _, folder = item.partition("=")
        f_rows, _, f_plan = summarize(Path(folder), rows.get("baseline"))
        f_rows.pop("stage 1: baseline from scratch", None)  # the same stage-1 runs as the main table
        follow_ups[label] = {"args": f_plan["args"], "commands": f_plan["commands"], "rows": f_rows}
        _print_rows(label, f_rows)
    result = {
        "what": "VLN-Trans ablation (paper Table 4) on the sample world's held-out houses (val_unseen); "
                "small preset, imitation only; mean ± standard error over seeds",
        "machine": "shared 2-core CPU, 1 torch thread per run, 2 runs at once, other helpers' jobs running "
                   "(timings are loaded-machine timings)",
        "args": pargs,
        "commands": planned["commands"],
        "rows": rows,
        "follow_ups": follow_ups,
    }
    out = Path(args.out) if args.out else RESULTS / "agent_ablation.json"
    write_json(out, result)
    _plot(curves, out.with_suffix(".png"))
    _print_rows("main", rows)


def _print_rows(label: str, rows: dict) -> None:
    print(f"--- {label}")
    for name, s in rows.items():
        line = (f"{name:40s} SR {100 * s['SR']['mean']:5.1f} ± {100 * s['SR']['se']:4.1f}  "
                f"SPL {100 * s['SPL']['mean']:5.1f} ± {100 * s['SPL']['se']:4.1f}  seeds {s['seeds']}")
        if "SR_minus_baseline" in s:
            d = s["SR_minus_baseline"]
            line += f"  ΔSR paired {100 * d['paired_mean']:+.1f} ± {100 * d['paired_se']:.1f}"
        print(line)


def _plot(curves: dict[str, dict[int, list[float]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for name, by_iter in curves.items():
        ax = axes[0] if name.startswith("stage 1") else axes[1]
        its = sorted(by_iter)
        means = [sum(by_iter[i]) / len(by_iter[i]) for i in its]
        ses = [mean_se(by_iter[i])[1] if len(by_iter[i]) > 1 else 0.0 for i in its]
        ax.errorbar(its, [100 * m for m in means], yerr=[100 * s for s in ses], label=name, capsize=2)
    axes[0].set_title("stage 1: baseline from scratch (val_unseen SR)")
    axes[1].set_title("stage 3: from the baseline's weights (val_unseen SR)")
    for ax in axes:
        ax.set_xlabel("iteration")
        ax.set_ylabel("SR %")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--work", required=True)
    r.add_argument("--data-dir", required=True, help="the sample world (with features)")
    r.add_argument("--syfis", required=True, help="SyFiS build of it (train split)")
    r.add_argument("--features", default=None)
    r.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    r.add_argument("--base-iters", type=int, default=300)
    r.add_argument("--translator-steps", type=int, default=200)
    r.add_argument("--iters", type=int, default=100, help="further iterations of every row")
    r.add_argument("--eval-every", type=int, default=50)
    r.add_argument("--finetune-eval-every", type=int, default=0, help="default: --eval-every")
    r.add_argument("--jobs", type=int, default=2)
    r.add_argument("--rows", nargs="*", default=None, help="row names to run (default: all)")
    q = sub.add_parser("report")
    q.add_argument("--work", required=True)
    q.add_argument("--out", default=None)
    q.add_argument("--follow-up", nargs="*", default=[], help="LABEL=WORK folders reported alongside")
    args = p.parse_args()
    if args.cmd == "run":
        if args.features is None:
            args.features = str(Path(args.data_dir) / "features" / "sample_features.h5")
        cmd_run(args)
    else:
        cmd_report(args)


if __name__ == "__main__":
    main()
