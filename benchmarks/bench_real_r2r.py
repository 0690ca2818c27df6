"""Real R2R on a CPU (issue 27; docs/agent.md "Real R2R on a CPU"): the small agent on the 14,039 human
R2R train instructions with oracle per-view features from the REVERIE boxes, against its controls.

Per seed, three training runs (the real CLI, ``nice``): **text** (annotation features), **blank**
(``--blank-instructions``: trained and evaluated on empty instructions) and **trained_on_zeros** (every
feature zero, in training and evaluation: what the instructions and the graph alone give). Then
evaluations of the text agent's final checkpoint on val_unseen: **text_zero_features** (the same agent,
every feature zeroed at evaluation) and, given ``--syfis NAME=BUILD``, that SyFiS build's val_unseen
instructions (each path's sub-instructions joined in order: ``syfis export fgr2r``, then ``syfis
eval-agent --episodes``). ``--shared`` adds **text_shared**: an agent trained from scratch on
annotation features whose label vectors are the text agent's learned word embeddings
(``--word-vectors``), the "shared embedding space" design. Scores are the final checkpoint's
(``latest.pt``; the small preset's learning rate decays to 0, so the last checkpoint is a settled one).

Protocol and decision rule, fixed before the runs: SR / SPL in % on all of val_unseen; every difference
is paired (same seeds, same paths) with a 95 % paths-bootstrap interval (2,000 resamples of the 783
val_unseen paths with replacement, numpy seed 0; a path carries all its instructions; with several seeds
each resample averages the seeds). A difference "holds" when its interval excludes 0.

Every step is resumable, run by run: a finished run has ``done.json`` (with its CPU seconds, user + sys
from ``os.wait4``), an interrupted one resumes from ``latest.pt`` (``--resume``), a finished evaluation
is its predictions file.

    nice -n 5 python benchmarks/bench_real_r2r.py run --work /tmp/realr2r --data-dir ../shared/data \\
        --iters 400 --seeds 0 --syfis syfis_paper=/tmp/syfis-vu
    python benchmarks/bench_real_r2r.py report --work /tmp/realr2r --iters 400 --seeds 0 \\
        --syfis syfis_paper

``report`` writes ``benchmarks/results/real_r2r.json`` and ``real_r2r.png`` (the curves).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

RESULTS = Path(os.environ.get("BENCH_RESULTS", Path(__file__).resolve().parent / "results"))
RUNS = ("text", "blank", "trained_on_zeros")
CONFIG = {"eval_every": 200, "checkpoint_every": 200, "log_every": 50, "eval_predictions": True}
BOOTSTRAP = 2000


def syfis_cmd(*args: str) -> list[str]:
    return ["nice", "-n", "5", sys.executable, "-m", "syfis.cli.app", *map(str, args)]


def timed(cmd: list[str], log: Path) -> float:
    """Run ``cmd`` with its output appended to ``log``; its CPU seconds (user + sys)."""
    print(" ".join(cmd), flush=True)
    with open(log, "a") as fh:
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"failed ({os.waitstatus_to_exitcode(status)}): {' '.join(cmd)}; see {log}")
    return usage.ru_utime + usage.ru_stime


def features(work: Path, data_dir: Path) -> tuple[Path, Path]:
    """The annotation features and an all-zero copy (same keys and width), each written once."""
    ann, zeros = work / "annotations.h5", work / "zeros.h5"
    if not ann.is_file():
        cpu = timed(syfis_cmd("features", "--from-annotations", "--data-dir", data_dir, "--out", ann),
                    work / "features.log")
        (work / "features.json").write_text(json.dumps({"cpu_s": cpu}))
    if not zeros.is_file():
        import h5py

        tmp = zeros.with_name(zeros.name + ".tmp")
        with h5py.File(ann, "r") as src, h5py.File(tmp, "w") as dst:
            for key in src:
                dst.create_dataset(key, shape=src[key].shape, dtype="f4", compression="gzip")  # all zero
            dst.attrs.update({**src.attrs, "kind": "zeros", "weights": "every feature zero"})
        os.replace(tmp, zeros)
    return ann, zeros


def train(work: Path, data_dir: Path, run: str, seed: int, iters: int, feats: Path) -> Path:
    out = work / f"{run}_s{seed}"
    if (out / "done.json").is_file():
        return out
    config = work / "config.json"
    config.write_text(json.dumps(CONFIG))
    cmd = syfis_cmd("train-agent", "--data-dir", data_dir, "--features", feats, "--preset", "small",
                    "--config", config, "--iters", iters, "--seed", seed, "--threads", "1", "--out", out)
    if (out / "latest.pt").is_file():
        cmd.append("--resume")
    if run == "blank":
        cmd.append("--blank-instructions")
    cpu = timed(cmd, work / f"{out.name}.log")  # a resumed run counts only its last part
    (out / "done.json").write_text(json.dumps({"cpu_s": cpu, "iters": iters, "cmd": cmd}))
    return out


def evaluate(work: Path, data_dir: Path, name: str, ckpt: Path, feats: Path, episodes: Path | None) -> None:
    preds = work / "evals" / f"{name}.json"
    if preds.is_file():
        return
    preds.parent.mkdir(exist_ok=True)
    cmd = syfis_cmd("eval-agent", ckpt, "--data-dir", data_dir, "--split", "val_unseen", "--features", feats,
                    "--threads", "1", "--out", preds)
    if episodes is not None:
        cmd += ["--episodes", str(episodes)]
    cpu = timed(cmd, work / "evals" / f"{name}.log")
    (work / "evals" / f"{name}.cpu.json").write_text(json.dumps({"cpu_s": cpu}))


def syfis_episodes(work: Path, name: str, build: Path) -> Path:
    """The build's val_unseen paths with their joined sub-instructions (``syfis export fgr2r``)."""
    out = work / "export" / name
    file = out / "FGSyFiS_val_unseen.json"
    if not file.is_file():
        subprocess.run(syfis_cmd("export", "fgr2r", "--data", build, "--split", "val_unseen", "--out", out),
                       check=True)
    return file


def cmd_run(args: argparse.Namespace) -> None:
    work, data_dir = Path(args.work), Path(args.data_dir).resolve()
    work.mkdir(parents=True, exist_ok=True)
    ann, zeros = features(work, data_dir)
    for seed in args.seeds:
        text = train(work, data_dir, "text", seed, args.iters, ann)
        evaluate(work, data_dir, f"text_zero_features_s{seed}", text / "latest.pt", zeros, None)
        for spec in args.syfis:
            name, build = spec.split("=", 1)
            evaluate(work, data_dir, f"{name}_s{seed}", text / "latest.pt", ann,
                     syfis_episodes(work, name, Path(build)))
        train(work, data_dir, "blank", seed, args.iters, ann)
        train(work, data_dir, "trained_on_zeros", seed, args.iters, zeros)
        if args.shared:
            train(work, data_dir, "text_shared", seed, args.iters, shared_features(work, data_dir, text))


def shared_features(work: Path, data_dir: Path, text: Path) -> Path:
    """Annotation features whose label vectors are the text agent's own word embeddings."""
    out = work / f"annotations_{text.name}_words.h5"
    if not out.is_file():
        timed(syfis_cmd("features", "--from-annotations", "--data-dir", data_dir, "--out", out,
                        "--word-vectors", text / "latest.pt"), work / "features.log")
    return out


# --- report ------------------------------------------------------------------------------------------


def scores(pred_file: Path, episodes_file: Path, graphs) -> dict[str, tuple[float, float]]:
    """instr_id -> (success, SPL) of a predictions file against its episodes."""
    from syfis.navigation.metrics import score_predictions_file
    from syfis.world.episodes import read_episodes

    episodes = read_episodes(episodes_file, require_path=True)
    _, rows = score_predictions_file(pred_file, episodes, graphs, allow_missing=True)
    return {r.instr_id: (r.SR, r.SPL) for r in rows}


def per_path(rows: dict[str, tuple[float, float]], paths: list[str],
             source: dict[str, str] | None = None) -> np.ndarray:
    """(paths, 3): per path, Σ success, Σ SPL and the number of instructions; ``source`` maps an
    episode file's path ids to the R2R ones (a SyFiS export's ``syfis-<id>`` -> its ``source_path_id``)."""
    index = {p: i for i, p in enumerate(paths)}
    out = np.zeros((len(paths), 3))
    for instr_id, (sr, spl) in rows.items():
        path_id = instr_id.rsplit("_", 1)[0]
        out[index[source[path_id] if source else path_id]] += (sr, spl, 1.0)
    return out


def source_path_ids(episodes_file: Path) -> dict[str, str]:
    """An exported episode file's path id -> the R2R path it was built from (``source_path_id``)."""
    return {str(r["path_id"]): str(r.get("source_path_id", r["path_id"]))
            for r in json.loads(episodes_file.read_text())}


def sr_spl(tables: list[np.ndarray], pick: np.ndarray | None = None) -> np.ndarray:
    """(SR, SPL) in %, the mean over seeds of each seed's instruction-weighted mean over (resampled) paths."""
    vals = []
    for t in tables:
        t = t if pick is None else t[pick]
        vals.append(100 * t[:, :2].sum(axis=0) / t[:, 2].sum())
    return np.mean(vals, axis=0)


def paired(a: list[np.ndarray], b: list[np.ndarray], rng_seed: int = 0) -> dict:
    """SR / SPL of a − b with the 95 % paths-bootstrap interval (same path resample for both)."""
    rng = np.random.default_rng(rng_seed)
    n = len(a[0])
    diffs = np.array([sr_spl(a, pick) - sr_spl(b, pick)
                      for pick in (rng.integers(0, n, n) for _ in range(BOOTSTRAP))])
    point = sr_spl(a) - sr_spl(b)
    lo, hi = np.percentile(diffs, [2.5, 97.5], axis=0)
    return {"SR": round(point[0], 2), "SR_95": [round(lo[0], 2), round(hi[0], 2)],
            "SPL": round(point[1], 2), "SPL_95": [round(lo[1], 2), round(hi[1], 2)]}


def curve(run_dir: Path) -> list[dict]:
    out = []
    for line in (run_dir / "log.jsonl").read_text().splitlines():
        rec = json.loads(line)
        if "eval" in rec:
            e = rec["eval"]
            out.append({"iter": e["iter"], "SR": round(100 * e["SR"], 2), "SPL": round(100 * e["SPL"], 2)})
    return out


def cmd_report(args: argparse.Namespace) -> None:
    from syfis.data.datadir import DataDir

    work = Path(args.work)
    data = DataDir.open(args.data_dir)
    graphs = data.graphs()
    human = data.episodes_file("r2r", "val_unseen")
    paths = sorted({str(r["path_id"]) for r in json.loads(human.read_text())})
    final = f"val_unseen_{args.iters}.json"
    tables: dict[str, list[np.ndarray]] = {}
    runs = [*RUNS, *(["text_shared"] if args.shared else [])]
    for run in runs:
        tables[run] = [per_path(scores(work / f"{run}_s{s}" / "predictions" / final, human, graphs), paths)
                       for s in args.seeds]
    tables["text_zero_features"] = [
        per_path(scores(work / "evals" / f"text_zero_features_s{s}.json", human, graphs), paths)
        for s in args.seeds]
    for name in args.syfis:
        file = work / "export" / name / "FGSyFiS_val_unseen.json"
        tables[name] = [per_path(scores(work / "evals" / f"{name}_s{s}.json", file, graphs), paths,
                                 source_path_ids(file)) for s in args.seeds]
    cpu = {run: [json.loads((work / f"{run}_s{s}" / "done.json").read_text())["cpu_s"] for s in args.seeds]
           for run in runs}
    diffs = {f"text - {k}": paired(tables["text"], tables[k]) for k in RUNS[1:] + ("text_zero_features",)}
    if args.shared:  # does vision help when labels live in the agent's word space?
        diffs["text_shared - trained_on_zeros"] = paired(tables["text_shared"], tables["trained_on_zeros"])
        diffs["text_shared - text"] = paired(tables["text_shared"], tables["text"])
    for name in args.syfis:  # the paths the build has rows for: their SyFiS text against their human ones
        common = tables[name][0][:, 2] > 0
        tables[f"text_on_{name}_paths"] = [t[common] for t in tables["text"]]
        diffs[f"{name} - text (same paths)"] = paired([t[common] for t in tables[name]],
                                                      tables[f"text_on_{name}_paths"])
    rows = {k: dict(zip(("SR", "SPL"), (round(float(v), 2) for v in sr_spl(t)), strict=True))
            for k, t in tables.items()}
    issue_keys = ("text", "blank", "text_zero_features", "trained_on_zeros", "syfis_paper", "syfis_default")
    feature_build = work / "features.json"
    result = {
        "iterations": args.iters, "seeds": args.seeds, "cpu_s": round(sum(map(sum, cpu.values())), 1),
        "val_unseen": {k: rows[k] for k in issue_keys if k in rows},
        "differences": diffs,
        "other_rows": {k: v for k, v in rows.items() if k not in issue_keys},
        "instructions": {k: int(sum(t[:, 2].sum() for t in tables[k]) / len(args.seeds)) for k in tables},
        "paths": {k: int(sum((t[:, 2] > 0).sum() for t in tables[k]) / len(args.seeds)) for k in tables},
        "cpu_s_per_run": {k: [round(v, 1) for v in vs] for k, vs in cpu.items()},
        "feature_build": json.loads(feature_build.read_text()) if feature_build.is_file() else None,
        "curves": {f"{run}_s{s}": curve(work / f"{run}_s{s}") for run in runs for s in args.seeds},
        "protocol": __doc__.split("Protocol and decision rule, fixed before the runs: ")[1].split("\n\n")[0],
        "features": "oracle annotation features (REVERIE boxes), not comparable with image features",
        "notes": args.note,
    }
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / args.name
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({k: result[k] for k in ("val_unseen", "other_rows", "differences")}, indent=1))
    plot(result, out.with_suffix(".png"))


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for name, points in result["curves"].items():
        ax.plot([p["iter"] for p in points], [p["SR"] for p in points], marker="o", label=name)
    ax.set_xlabel("iteration (batch 16)")
    ax.set_ylabel("val_unseen SR (%)")
    ax.set_ylim(bottom=0)  # unzoomed: differences read against the whole scale
    ax.set_title("Real R2R, small preset, oracle annotation features")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    for name in ("run", "report"):
        s = sub.add_parser(name)
        s.add_argument("--work", required=True)
        s.add_argument("--data-dir", default=os.environ.get("SYFIS_SHARED_DATA", "../shared/data"))
        s.add_argument("--iters", type=int, default=400)
        s.add_argument("--seeds", type=int, nargs="+", default=[0])
        s.add_argument("--shared", action="store_true",
                       help="also train text_shared: label vectors from the text agent's word embeddings")
        s.add_argument("--syfis", nargs="*", default=[],
                       help="run: NAME=BUILD (a syfis build with a val_unseen split); report: NAME")
    sub.choices["report"].add_argument("--name", default="real_r2r.json")
    sub.choices["report"].add_argument("--note", default="")
    args = p.parse_args()
    t0 = time.time()
    {"run": cmd_run, "report": cmd_report}[args.cmd](args)
    print(f"{args.cmd}: {time.time() - t0:.0f} s wall")


if __name__ == "__main__":
    main()
