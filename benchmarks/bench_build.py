"""Benchmark of `syfis build` at R2R, PREVALENT and ScaleVLN scale (issues #5, #12, #21). Not a test: run
on demand. Its builds run under `nice -n 10` already: do not nice the script too (nice values add up,
and at 19 a loaded machine starves the builds).

    python benchmarks/bench_build.py [--data-dir ../shared/data] [--work /tmp/syfis-bench-build]
                                     [--num 1076818] [--big 4900000] [--workers 2]
                                     [--baseline-src DIR | --baseline-commit REV] [--density]

1. samples 1,076,818 and 4,900,000 augmentation trajectories with `syfis paths` (untimed; it streams
   its records to the file, so generating them needs no memory to speak of);
2. warms the landmark table with the `annotations` detector (REVERIE BBox) on every view of every scan
   (`syfis landmarks --all-views`, untimed), and a second table with only the views R2R train needs
   (a build with detection), so that R2R train's start-up is not dominated by reading 380k views;
3. times, from that warm table and side by side in one run, `syfis build` of R2R train, of the
   1,076,818 and of the 4,900,000 trajectories — the memory of the largest process and of all
   processes, and the CPU time, which a streaming build keeps flat and linear in the input;
4. with ``--baseline-src DIR`` (a copy of an older checkout with ``cli/`` copied to ``syfis/cli``), or
   ``--baseline-commit REV[,REV…]`` (copies made here from ``git worktree add`` of each REV), runs R2R
   train, the sample world's train split and the 1,076,818 build with that code too, alternating with
   this code (this, each before, this again), and checks that each before-build holds the same rows as
   this code's, shard by shard (``same_rows_as_this_code``; a REV before a deliberate wording change
   gives False);
5. with ``--density``, repeats the 1,076,818 build (with 1 and with --workers processes) from a
   *density-filled* copy of the table — every view that REVERIE leaves empty gets the five largest
   objects seen from its viewpoint — so that most steps become rows, closer to CLIP top-5 labels on
   every view. That table is synthetic and only measures throughput, size and memory at higher density;
6. profiles where the time goes: the pipeline's own per-stage wall and CPU seconds (meta/info.json)
   and a cProfile (CPU-time clock) of the shard stage on a slice of the trajectories, grouped into
   Parquet encoding, draws, column construction, reading the spill and the rest.

Each build runs in a subprocess; wall time, CPU time (user + sys of the process tree) and peak
memory (RSS of the largest process; RSS and PSS summed over the process tree, sampled every 0.1 s —
forked workers share pages with their parent, which the RSS sum counts once per process) are
recorded. The machine is shared, so wall time on a loaded machine exceeds CPU time; both are reported,
with the load average around each run and an *unloaded wall estimate*: the CPU seconds of the serial
part (everything but the shard stage) plus the shard stage's CPU seconds divided by the workers —
what the build takes when it has its cores to itself. Results go to benchmarks/results/build.json.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# The authors' released script on equivalent input, on this machine (issue #5): indented JSON size.
REFERENCE_JSON_BYTES = 2.3e9
TARGETS = {"wall_s": 30.0, "peak_rss_bytes": 1 << 30, "disk_bytes": REFERENCE_JSON_BYTES / 4,
           # issue #12: 1.07M paths (REVERIE table, 2 workers) as fast as before the streaming build;
           # 4.9M paths within 1 GiB for every process and at most 4.7x the CPU of 1.07M.
           "wall_1076818_s": 16.0, "cpu_ratio_4900000_to_1076818": 4.7}


def _tree_memory(root: int) -> tuple[int, int, int]:
    """(sum of RSS, sum of PSS, largest single RSS) over ``root`` and its descendants, bytes, from /proc.

    RSS counts the pages forked workers share with their parent once per process; PSS splits each
    shared page between its sharers, so the PSS sum is the memory the build really occupies.
    """
    children: dict[int, list[int]] = {}
    rss: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/status") as f:
                status = f.read()
        except OSError:
            continue
        fields = dict(line.split(":", 1) for line in status.splitlines() if ":" in line)
        pid, ppid = int(entry), int(fields.get("PPid", "0").strip())
        children.setdefault(ppid, []).append(pid)
        rss[pid] = int(fields.get("VmRSS", "0 kB").split()[0]) * 1024
    total_rss, total_pss, largest, todo = 0, 0, 0, [root]
    while todo:
        pid = todo.pop()
        total_rss += rss.get(pid, 0)
        largest = max(largest, rss.get(pid, 0))
        try:
            with open(f"/proc/{pid}/smaps_rollup") as f:
                total_pss += sum(int(line.split()[1]) * 1024 for line in f if line.startswith("Pss:"))
        except OSError:
            pass
        todo.extend(children.get(pid, []))
    return total_rss, total_pss, largest


def timed(cmd: list[str], log: Path) -> dict:
    """Run ``cmd``; wall, CPU and peak memory of its process tree.

    ``os.wait4`` gives this run's own rusage (the process and the workers it reaped): CPU = user + sys,
    and ``ru_maxrss`` = the largest single process of the run (``RUSAGE_CHILDREN`` of this script would
    be the maximum over earlier runs too). RSS/PSS sums over the tree are sampled every 0.1 s.
    """
    start = time.perf_counter()
    with log.open("w") as out:
        # Not from the repository: `python -m` puts the working directory first on sys.path, ahead of
        # PYTHONPATH, so a run meant for another copy of the code would import this checkout's.
        proc = subprocess.Popen(cmd, cwd=log.parent, stdout=out, stderr=subprocess.STDOUT,
                                env={**os.environ, "COLUMNS": "120"})
    peak = [0, 0]
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            rss, pss, _largest = _tree_memory(proc.pid)
            peak[0], peak[1] = max(peak[0], rss), max(peak[1], pss)
            time.sleep(0.1)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    _pid, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    done.set()
    sampler.join()
    proc.returncode = rc = os.waitstatus_to_exitcode(status)
    if rc != 0:
        raise SystemExit(f"{' '.join(cmd)} failed (exit {rc}); see {log}")
    return {"wall_s": round(wall, 2), "cpu_s": round(usage.ru_utime + usage.ru_stime, 2),
            "peak_rss_largest_process_bytes": usage.ru_maxrss * 1024, "peak_rss_process_tree_bytes": peak[0],
            "peak_pss_process_tree_bytes": peak[1]}


# With --this-commit: "this code" is a copy of that commit too, so the working tree may change meanwhile.
THIS_SRC: list[Path] = []


def syfis(*args: str) -> list[str]:
    env = ["env", f"PYTHONPATH={THIS_SRC[0]}"] if THIS_SRC else []
    return [*env, "nice", "-n", "10", sys.executable, "-m", "syfis.cli.app", *args]


def baseline_src(commit: str, work: Path) -> Path:
    """A copy of the code at ``commit`` importable as ``syfis`` (with its CLI and vocab/): PYTHONPATH."""
    src = work / f"before-{commit}-src"
    if (src / "syfis" / "cli" / "app.py").is_file():
        return src
    tree = work / f"before-{commit}"
    if not tree.is_dir():
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), commit], cwd=REPO, check=True,
                       capture_output=True)
    shutil.rmtree(src, ignore_errors=True)
    shutil.copytree(tree / "syfis", src / "syfis")
    shutil.copytree(tree / "cli", src / "syfis" / "cli")  # installed as syfis.cli (pyproject package-dir)
    shutil.copytree(tree / "vocab", src / "vocab")  # syfis.io.resources.vocab_dir: beside the package
    return src


def baseline(src: Path, *args: str) -> list[str]:
    """The same command run with the code at ``src`` (``src`` first on sys.path)."""
    return ["env", f"PYTHONPATH={src}", "nice", "-n", "10", sys.executable, "-m", "syfis.cli.app", *args]


def split_summary(out: Path, split: str) -> dict:
    from syfis.dataset import load_info

    entry = load_info(out).splits[split].to_dict()
    disk = sum(p.stat().st_size for p in (out / "data").glob(f"{split}-*.parquet"))
    return {"trajectories": entry["trajectories"], "steps": entry["steps"], "rows": entry["rows"],
            "shards": entry["num_shards"], "disk_bytes": disk,
            "bytes_per_row": round(disk / max(1, entry["rows"]), 1),
            "dropped_steps": entry["dropped_steps"], "fallback_rate": round(entry["fallback_rate"], 4),
            "negatives_per_row": round(entry["negatives_per_row"], 3), "categories": entry["categories"],
            # One digest of every shard file's sha256: equal digests = byte-identical files.
            "shards_sha256": _digest_of([s["sha256"] for s in entry["shards"]]),
            "stages": {s["name"]: {"seconds": round(s["seconds"], 2), "cpu_seconds": s.get("cpu_seconds"),
                                   "in": s["inputs"], "out": s["outputs"], "peak_rss_mb": s["peak_rss_mb"]}
                       for s in entry["pipeline"]}}


def _same_rows(a: Path, b: Path, split: str) -> bool:
    import pyarrow.parquet as pq

    shards_a = sorted((a / "data").glob(f"{split}-*.parquet"))
    shards_b = sorted((b / "data").glob(f"{split}-*.parquet"))
    return [p.name for p in shards_a] == [p.name for p in shards_b] and all(
        pq.read_table(x).equals(pq.read_table(y)) for x, y in zip(shards_a, shards_b, strict=True))


def same_rows(a: Path, b: Path, split: str) -> bool:
    """Whether two builds hold the same rows, shard by shard (row groups may differ).

    Compared in a spawned process: a forked child's ``ru_maxrss`` starts from its parent's, so tables
    loaded here would show up as the "largest process" of every build run after.
    """
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(1) as pool:
        return pool.apply(_same_rows, (a, b, split))


def _digest_of(values: list[str]) -> str:
    import hashlib

    return hashlib.sha256("\n".join(values).encode()).hexdigest()


def unloaded_wall_estimate(run: dict, workers: int) -> float:
    """Serial CPU (start-up and the once-per-build stages) + shard-stage CPU spread over the workers."""
    shard_cpu = run["stages"]["assemble_and_write"]["cpu_seconds"] or 0.0
    used = max(1, min(workers, os.cpu_count() or 1, run["shards"]))
    return round(run["cpu_s"] - shard_cpu + shard_cpu / used, 2)


def measured(cmd: list[str], log: Path, out: Path, split: str, workers: int) -> dict:
    """``timed`` + the split's summary + load averages around the run + the unloaded estimate."""
    load_before = os.getloadavg()
    run = {**timed(cmd, log), **split_summary(out, split), "workers": workers}
    run["load_avg_before"], run["load_avg_after"] = load_before, os.getloadavg()
    run["unloaded_wall_estimate_s"] = unloaded_wall_estimate(run, workers)
    return run


def density_filled_table(source: Path, target: Path, annotations: Path) -> dict:
    """A copy of a landmark table in which every empty view gets its viewpoint's objects.

    REVERIE labels only objects near the camera, so most views are empty; here an empty view takes the
    five largest objects seen anywhere from its viewpoint (score = largest box area / image area).
    Synthetic: for measuring the build at CLIP-like density only.
    """
    import pyarrow.parquet as pq

    from syfis.io.jsonio import read_json
    from syfis.landmarks.annotations import AnnotationsDetector, view_areas
    from syfis.landmarks.table import LandmarkTable

    clean = AnnotationsDetector(annotations).clean
    table = LandmarkTable.read(source)
    filled = LandmarkTable({"detector": "benchmark-density-fill", "source": table.detector_id})
    per_vp: dict[tuple[str, str], tuple] = {}
    borrowed = 0
    for (scan, vp, ix), det in sorted(table.rows.items()):
        if not det[0]:
            if (scan, vp) not in per_vp:
                file = annotations / f"{scan}_{vp}.json"
                best: dict[str, float] = {}
                if file.is_file():
                    for pairs in view_areas(read_json(file), vp, file).values():
                        for raw, area in pairs:
                            name = clean(raw)
                            best[name] = max(best.get(name, 0.0), area / (640 * 480))
                ranked = sorted(best.items(), key=lambda p: (-p[1], p[0]))[:5]
                per_vp[(scan, vp)] = (tuple(n for n, _ in ranked), tuple(v for _, v in ranked))
            det = per_vp[(scan, vp)]
            borrowed += bool(det[0])
        filled.rows[(scan, vp, ix)] = det
    target.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(filled.to_arrow(), target, compression="zstd")
    return {"views": len(filled), "filled_from_viewpoint": borrowed}


# How the shard stage's own CPU time is grouped in the profile (first match of the function's file/name).
PROFILE_GROUPS = (
    ("parquet_encoding", ("write_table",)),
    ("draws", ("syfis/builder/draws.py", "syfis/builder/assembly.py")),
    ("columns", ("syfis/builder/columns.py", "pyarrow/compute.py", "pyarrow/array", "from_arrays")),
    ("steps_and_slicing", ("syfis/builder/steps.py", "syfis/builder/trajectories.py")),
    ("reading_the_spill", ("syfis/builder/spill.py", "pyarrow/ipc")),
)


def profile_shard_stage(data_dir: Path, trajectories: Path, table: Path, out: Path, num: int) -> dict:
    """cProfile (CPU clock) of the shard stage — assembly + Parquet writing — over ``num`` trajectories."""
    import tempfile
    from collections import Counter

    from syfis.builder import pipeline, resolve_config, shards
    from syfis.dataset import ShardCounts

    cfg = resolve_config({"trajectories_per_shard": num},
                         {"split": "aug", "data_dir": str(data_dir), "trajectories": str(trajectories),
                          "landmark_table": str(table), "out": str(out)})
    spill = Path(tempfile.mkdtemp(dir=out))
    prepared = pipeline.prepare(cfg, spill, say=lambda *a: None, progress=False)
    work = pipeline.plan_shards(prepared, [0], spill)
    stats = ShardCounts()
    profiler = cProfile.Profile(time.process_time)
    start = time.process_time()
    profiler.enable()
    with_tier = work.sets.selection is not None  # --landmark-rule default writes the tier column
    with shards.open_writer(out / "profile.parquet", work.fingerprint, with_tier) as writer:
        for trajs in shards.shard_chunks(work, 0):
            shards.write_chunk(writer, shards.assemble_chunk(work, trajs, stats))
    profiler.disable()
    cpu = time.process_time() - start
    ps = pstats.Stats(profiler)
    def group_of(func: tuple) -> str:
        where = f"{func[0]}:{func[2]}"
        return next((g for g, keys in PROFILE_GROUPS if any(k in where for k in keys)), "other")

    groups: Counter = Counter()
    for func, (_cc, _nc, own, _cum, callers) in ps.stats.items():
        group = group_of(func)
        if group == "other" and callers:  # a numpy/builtin call: charge it to its callers' groups
            total = sum(c[3] for c in callers.values()) or 1.0
            for caller, c in callers.items():
                groups[group_of(caller)] += own * c[3] / total
        else:
            groups[group] += own
    text = io.StringIO()
    stats_view = pstats.Stats(profiler, stream=text)
    stats_view.strip_dirs()  # machine paths do not belong in committed results
    stats_view.sort_stats("tottime").print_stats(15)
    top = [line.strip() for line in text.getvalue().splitlines() if "(" in line and ".py:" in line][:15]
    return {"trajectories": num, "rows": stats.rows, "cpu_s": round(cpu, 2),
            "rows_per_cpu_s": round(stats.rows / cpu),
            "own_cpu_s_by_group": {g: round(v, 3) for g, v in groups.most_common()},
            "top_by_own_time": top}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data-dir", type=Path, default=REPO.parent / "shared" / "data")
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "syfis-bench-build")
    ap.add_argument("--num", type=int, default=1_076_818)
    ap.add_argument("--big", type=int, default=4_900_000, help="the ScaleVLN-sized input (0: skip)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--baseline-src", type=Path, default=None)
    ap.add_argument("--baseline-commit", default=None,
                    help="e.g. 419b2bd: the code before issue 21; several comma-separated (419b2bd,ed710d8) "
                         "run side by side, each named paths_N_baseline_REV")
    ap.add_argument("--this-commit", default=None,
                    help="run 'this code' from a copy of this commit, not the working tree")
    ap.add_argument("--only", default=None,
                    help="comma-separated builds to run (r2r_train, sample_world_train, paths_N)")
    ap.add_argument("--density", action="store_true", help="also the density-filled runs")
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results" / "build.json")
    args = ap.parse_args()
    work = args.work
    work.mkdir(parents=True, exist_ok=True)
    baselines: dict[str, Path] = {}  # run-name suffix -> the code
    if args.baseline_src is not None:
        baselines["_baseline"] = args.baseline_src
    for commit in (args.baseline_commit.split(",") if args.baseline_commit else []):
        baselines[f"_baseline_{commit}"] = baseline_src(commit, work)
    if args.this_commit is not None:
        THIS_SRC.append(baseline_src(args.this_commit, work))
        sys.path.insert(0, str(THIS_SRC[0]))  # the in-process profile below imports that code too
    data = ["--data-dir", str(args.data_dir)]
    result: dict = {"machine": {"cpus": os.cpu_count(), "load_avg_at_start": os.getloadavg()},
                    "targets": TARGETS, "reference_json_bytes": REFERENCE_JSON_BYTES, "workers": args.workers}
    sizes = [args.num] + ([args.big] if args.big else [])
    paths = {n: work / f"aug_paths_{n}.json" for n in sizes}
    result["paths_generation"] = {}
    for n, file in paths.items():
        if not file.is_file():
            cmd = syfis("paths", "--num", str(n), *data, "--out", str(file))
            result["paths_generation"][str(n)] = timed(cmd, work / f"paths_{n}.log")
    # Warm-up (untimed as a build): every view of every scan into one table.
    table = work / "warm" / "landmarks" / "annotations.parquet"
    if not table.is_file():
        cmd = syfis("landmarks", "--detector", "annotations", "--all-views", *data, "--table", str(table))
        result["table_warmup"] = timed(cmd, work / "warm.log")
    train_table = work / "warm_train" / "landmarks" / "annotations.parquet"
    if not train_table.is_file():
        cmd = syfis("build", "--split", "train", *data, "--detector", "annotations",
                    "--out", str(work / "warm_train"))
        result["train_table_warmup"] = timed(cmd, work / "warm_train.log")
    builds = [("r2r_train", "train", [], train_table), ("sample_world_train", "train", [], None)] + [
        (f"paths_{n}", "aug", ["--trajectories", str(paths[n])], table) for n in sizes]
    if args.only:
        builds = [b for b in builds if b[0] in args.only.split(",")]
    runs = {}

    def run(name: str, split: str, extra: list[str], tab: Path | None, workers: int,
            src: Path | None = None) -> Path:
        out = work / name
        shutil.rmtree(out, ignore_errors=True)
        # No table: the sample world (no --data-dir), its REVERIE-style annotations detected each time.
        inputs = [*data, "--landmark-table", str(tab)] if tab is not None else []
        args_ = ["build", "--split", split, *inputs, "--out", str(out), "--workers", str(workers), *extra]
        cmd = baseline(src, *args_) if src is not None else syfis(*args_)
        runs[name] = measured(cmd, work / f"{name}.log", out, split, workers)
        return out

    for name, split, extra, tab in builds:
        this_out = run(name, split, extra, tab, args.workers)
        if baselines and name != f"paths_{args.big}":
            for suffix, src in baselines.items():
                before_out = run(f"{name}{suffix}", split, extra, tab, args.workers, src)
                # The speed work must not move a row (file bytes may differ: row groups are chunks).
                runs[f"{name}{suffix}"]["same_rows_as_this_code"] = same_rows(this_out, before_out, split)
                shutil.rmtree(before_out, ignore_errors=True)
            shutil.rmtree(run(f"{name}_again", split, extra, tab, args.workers), ignore_errors=True)
        shutil.rmtree(this_out, ignore_errors=True)  # the 4.9M output is ~0.5 GB
    if args.density:
        dense = work / "dense" / "table.parquet"
        if not dense.is_file():  # deterministic from the warm table: cached like the paths file
            result["density_fill"] = density_filled_table(table, dense, args.data_dir / "reverie_bbox")
        for workers in sorted({1, args.workers}):
            out = run(f"paths_{args.num}_density_filled_workers{workers}", "aug",
                      ["--trajectories", str(paths[args.num])], dense, workers)
            shutil.rmtree(out, ignore_errors=True)
    for run_ in runs.values():
        run_["steps_per_wall_s"] = round(run_["steps"] / run_["wall_s"])
        run_["steps_per_cpu_s"] = round(run_["steps"] / run_["cpu_s"])
        run_["disk_vs_reference_json"] = round(run_["disk_bytes"] / REFERENCE_JSON_BYTES, 4)
    result["runs"] = runs
    if args.big and f"paths_{args.num}" in runs and f"paths_{args.big}" in runs:
        small, big = runs[f"paths_{args.num}"], runs[f"paths_{args.big}"]
        result["scaling"] = {
            "trajectories_ratio": round(args.big / args.num, 3),
            "cpu_ratio": round(big["cpu_s"] / small["cpu_s"], 3),
            "largest_process_bytes": [small["peak_rss_largest_process_bytes"],
                                      big["peak_rss_largest_process_bytes"]],
            "pss_all_processes_bytes": [small["peak_pss_process_tree_bytes"],
                                        big["peak_pss_process_tree_bytes"]],
        }
    profile_out = work / "profile"
    shutil.rmtree(profile_out, ignore_errors=True)
    profile_out.mkdir(parents=True)
    result["profile_shard_stage"] = profile_shard_stage(
        args.data_dir, paths[args.num], table, profile_out, min(args.num, 100_000))
    result["machine"]["load_avg_at_end"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    shown = ("wall_s", "cpu_s", "unloaded_wall_estimate_s", "load_avg_before",
             "peak_rss_largest_process_bytes", "peak_pss_process_tree_bytes", "rows", "disk_bytes")
    print(json.dumps({k: {m: v[m] for m in shown} for k, v in runs.items()}, indent=2))
    print(json.dumps(result.get("scaling"), indent=2))


if __name__ == "__main__":
    main()
