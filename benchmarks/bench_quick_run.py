"""The README's quick run, `syfis train-agent` with its defaults (small preset) on the default sample world,
against the same run on blank instructions, over several seeds: does the agent read the instructions?

Each run is the real CLI (``python -m syfis.cli.app train-agent``, no ``--data-dir``: the built-in sample
world), under ``nice``, ``--threads 1``; a ``--config`` file sets only the seed and the variant's overrides
of the preset. ``--blank-instructions`` is the blank control (trained and evaluated on empty instructions,
as ``benchmarks/bench_agent.py`` and ``bench_agent_ablation.py`` do). The score of a run is its final
evaluation on val_unseen (the sample world's held-out houses, all 360 instructions), as the quick run
prints it. CPU seconds (user + sys of the run's process, from ``os.wait4``) are the cost figure; wall
seconds are taken on a shared, loaded machine.

    nice -n 10 python benchmarks/bench_quick_run.py run --work /tmp/quick --variant preset --seeds 0 1 2
    nice -n 10 python benchmarks/bench_quick_run.py run --work /tmp/quick --variant before \\
        --set lr=5e-4 iters=300 --seeds 0 1 2
    python benchmarks/bench_quick_run.py report --work /tmp/quick --before before --after preset

``report`` writes ``benchmarks/results/agent_quick_run.json``.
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
KINDS = ("instructions", "blank")


def run_dir(work: Path, variant: str, kind: str, seed: int) -> Path:
    return work / f"{variant}_{kind}_s{seed}"


def _command(out: Path, config: Path, blank: bool) -> list[str]:
    cmd = ["nice", "-n", "10", sys.executable, "-m", "syfis.cli.app", "train-agent", "--threads", "1",
           "--out", str(out), "--config", str(config)]
    return cmd + (["--blank-instructions"] if blank else [])


def _start(work: Path, variant: str, kind: str, seed: int, overrides: dict) -> tuple[subprocess.Popen, dict]:
    out = run_dir(work, variant, kind, seed)
    config = work / "cfg" / f"{out.name}.json"
    config.parent.mkdir(parents=True, exist_ok=True)
    config.write_text(json.dumps({"seed": seed, **overrides}) + "\n")
    cmd = _command(out, config, kind == "blank")
    log = open(work / f"{out.name}.log", "w")  # noqa: SIM115 (closed when the run ends, in run())
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
    return proc, {"out": out, "cmd": cmd, "t0": time.time(), "log": log, "overrides": overrides}


def run(args: argparse.Namespace) -> None:
    work = Path(args.work)
    overrides = {k: json.loads(v) for k, v in (kv.split("=", 1) for kv in args.set)}
    todo = [(kind, seed) for seed in args.seeds for kind in args.kinds]
    running: dict[int, tuple[subprocess.Popen, dict]] = {}
    while todo or running:
        while todo and len(running) < args.jobs:
            kind, seed = todo.pop(0)
            if run_dir(work, args.variant, kind, seed).exists():
                continue  # done, or started by another driver on the same work folder
            proc, info = _start(work, args.variant, kind, seed, overrides)
            running[proc.pid] = (proc, info)
        if not running:
            break
        pid, status, usage = os.wait4(-1, 0)
        if pid not in running:
            continue
        proc, info = running.pop(pid)
        proc.returncode = os.waitstatus_to_exitcode(status)
        info["log"].close()
        if proc.returncode != 0:
            print(f"{info['out'].name} failed ({proc.returncode}); see {work / (info['out'].name + '.log')}",
                  flush=True)
            continue
        cost = {"cpu_seconds": round(usage.ru_utime + usage.ru_stime, 1),
                "wall_seconds": round(time.time() - info["t0"], 1),
                "command": " ".join(info["cmd"]), "overrides": info["overrides"]}
        (info["out"] / "cost.json").write_text(json.dumps(cost, indent=1) + "\n")
        print(info["out"].name, final_eval(info["out"]).get("SR"), cost["cpu_seconds"], flush=True)


def evals(out: Path) -> list[dict]:
    lines = (out / "log.jsonl").read_text().splitlines()
    return [r["eval"] for r in map(json.loads, lines) if "eval" in r]


def final_eval(out: Path) -> dict:
    records = evals(out)
    return records[-1] if records else {}


def mean_se(xs: list[float]) -> dict:
    n = len(xs)
    mean = sum(xs) / n
    sd = math.sqrt(sum((x - mean) ** 2 for x in xs) / (n - 1)) if n > 1 else float("nan")
    return {"n": n, "mean": round(mean, 2), "se": round(sd / math.sqrt(n), 2), "min": round(min(xs), 2)}


def summarize_variant(work: Path, variant: str) -> dict:
    seeds = sorted({int(p.name.rsplit("_s", 1)[1]) for p in work.glob(f"{variant}_instructions_s*")
                    if (p / "cost.json").is_file()})
    runs, gaps = [], []
    for seed in seeds:
        row: dict = {"seed": seed}
        for kind in KINDS:
            out = run_dir(work, variant, kind, seed)
            if not (out / "cost.json").is_file():
                continue
            fin = final_eval(out)
            cost = json.loads((out / "cost.json").read_text())
            row[kind] = {"SR": round(100 * fin["SR"], 2), "SPL": round(100 * fin["SPL"], 2),
                         "iter": fin["iter"], "cpu_seconds": cost["cpu_seconds"],
                         "wall_seconds": cost["wall_seconds"],
                         "every_eval_SR": [round(100 * e["SR"], 2) for e in evals(out)]}
            row["overrides"] = cost["overrides"]
            if "note" in cost:
                row[kind]["note"] = cost["note"]
        if "blank" in row:
            row["gap_SR"] = round(row["instructions"]["SR"] - row["blank"]["SR"], 2)
            gaps.append(row["gap_SR"])
        runs.append(row)
    out = {"runs": runs,
           "SR_instructions": mean_se([r["instructions"]["SR"] for r in runs]),
           "cpu_seconds_instructions": mean_se([r["instructions"]["cpu_seconds"] for r in runs])}
    blanks = [r["blank"]["SR"] for r in runs if "blank" in r]
    if blanks:
        out["SR_blank"] = mean_se(blanks)
        out["gap_SR"] = mean_se(gaps)
    return out


def report(args: argparse.Namespace) -> None:
    work = Path(args.work)
    result = {
        "what": "the README quick run (`syfis train-agent`, small preset defaults, default sample world) vs "
                "the same run with --blank-instructions; SR/SPL in % on val_unseen (3 held-out houses, 360 "
                "instructions) at the run's final evaluation; gap = instructions - blank, paired by seed",
        "machine": "shared 2-core CPU, 1 torch thread per run, at most 2 runs at once, other jobs running "
                   "(cpu_seconds are user+sys of the run; wall seconds are loaded-machine timings)",
        "variants": {name: summarize_variant(work, name) for name in args.variants},
        "notes": args.note,
    }
    path = RESULTS / "agent_quick_run.json"
    from syfis.io.jsonio import dumps_finite  # NaN (a standard error of one seed) is written as null

    path.write_text(dumps_finite(result, indent=1) + "\n")
    print("| preset | seed | SR instructions | SR blank | gap | SPL instructions | SPL blank "
          "| CPU s (instr / blank) |")
    print("|---|---|---|---|---|---|---|---|")
    for name, v in result["variants"].items():
        for r in v["runs"]:
            i, b = r["instructions"], r.get("blank", {})
            nan = float("nan")
            print(f"| {name} | {r['seed']} | {i['SR']:.1f} | {b.get('SR', nan):.1f} | "
                  f"{r.get('gap_SR', nan):+.1f} | {i['SPL']:.1f} | {b.get('SPL', nan):.1f} | "
                  f"{i['cpu_seconds']:.0f} / {b.get('cpu_seconds', nan):.0f} |")
        print(name, "instr", v["SR_instructions"], "blank", v.get("SR_blank"), "gap", v.get("gap_SR"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--work", required=True)
    r.add_argument("--variant", required=True, help="a name for this set of overrides")
    r.add_argument("--set", nargs="*", default=[], help="preset overrides KEY=JSON")
    r.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    r.add_argument("--kinds", nargs="+", choices=KINDS, default=list(KINDS))
    r.add_argument("--jobs", type=int, default=2)
    p = sub.add_parser("report")
    p.add_argument("--work", required=True)
    p.add_argument("--variants", nargs="+", required=True)
    p.add_argument("--note", action="append", default=[], help="a line for the result's notes")
    args = parser.parse_args()
    (run if args.cmd == "run" else report)(args)


if __name__ == "__main__":
    main()
