"""CLIP landmarks from one precomputed view-feature file of the real layout, and a PREVALENT-size build.

Not a test: run on demand, `nice`d. Issue 13 item 4.

    python benchmarks/bench_clip_features.py [--data-dir ../shared/data] [--work /tmp/syfis-bench-clipfeat]
                                             [--model ViT-B-32] [--num 1076818] [--workers 2]

1. writes a synthetic feature file in the R2R TSV layout of the public CLIP releases (CLIP-ViT-B-32-
   views.tsv): every included viewpoint of every scan of ``--data-dir/connectivity`` × 36 views ×
   512 seeded random float32 values — under ``--work`` (never in the repository);
2. loads the clip detector (``--model``, random weights: nothing to download) and embeds the 460-label
   vocabulary once (timed apart), then labels **all views of all scans** from the file (index the TSV,
   read each viewpoint's 36 vectors, one batched matmul against the label matrix, softmax, top-5, write
   the landmark table), and separately the views an R2R train build needs, into a fresh table;
   each in a spawned child process, whose wall, CPU and peak RSS are recorded;
3. samples 1,076,818 trajectories with ``syfis paths`` (untimed) and times ``syfis build`` of them from
   the all-views table (``--detector clip --image-embeddings FILE``: every needed view is already in
   the table, so nothing is recomputed), in a subprocess (wall, CPU, peak memory: see bench_build.py);
4. runs the issue's "done when" command, ``syfis build --split train --detector clip
   --image-embeddings FILE --clip-model … --clip-pretrained …`` into a fresh folder (the build labels
   the views it needs itself), and records its dropped steps by reason.

Results: benchmarks/results/clip_features.json.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_build import measured, syfis, timed  # noqa: E402  (the shared subprocess measurements)

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results" / "clip_features.json"
WIDTH = 512  # ViT-B-32's embed width: the width of CLIP-ViT-B-32-views.tsv
TARGETS = {"label_all_views_s": 60.0, "build_wall_s": 30.0}


def write_synthetic_features(connectivity: Path, path: Path, width: int, seed: int = 0) -> dict:
    """All included viewpoints × 36 views of random vectors, in the R2R TSV layout (scan by scan)."""
    from syfis.features.stores import write_tsv_features
    from syfis.world.graph import GraphStore

    graphs = GraphStore(connectivity)
    rng = np.random.default_rng(seed)
    start, viewpoints = time.perf_counter(), 0
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        with path.with_name(path.name + ".tmp").open("wb") as out:
            for scan in sorted(graphs.scans()):
                feats = {f"{scan}_{vp}": rng.standard_normal((36, width), dtype=np.float32)
                         for vp in sorted(graphs[scan].viewpoints)}
                part = Path(tmp) / "part.tsv"
                write_tsv_features(part, feats)  # the one TSV writer; scans are appended in order
                out.write(part.read_bytes())
                viewpoints += len(feats)
        os.replace(path.with_name(path.name + ".tmp"), path)
    return {"viewpoints": viewpoints, "views": viewpoints * 36, "width": width,
            "bytes": path.stat().st_size, "seconds": round(time.perf_counter() - start, 1)}


def cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def rss_bytes() -> int:
    with open("/proc/self/status") as f:
        line = next(x for x in f if x.startswith("VmRSS:"))
    return int(line.split()[1]) * 1024


def label(which: str, data_dir: Path, features: Path, model: str, table: Path) -> dict:
    """Load + text tower, then detect ``which`` views ("train" or "all") from ``features`` into a fresh
    ``table``; timings. Runs in a spawned child, so its peak RSS is its own and the builds this script
    starts later do not inherit a large parent's pages in their ``ru_maxrss``."""
    import torch

    from syfis.data.datadir import DataDir
    from syfis.landmarks import all_views, detect, make_detector, views_needed
    from syfis.world.episodes import read_episodes

    data = DataDir.open(data_dir)
    graphs = data.graphs()
    views = (views_needed(graphs, read_episodes(data.r2r_file("train"))) if which == "train"
             else all_views(graphs))
    shutil.rmtree(table.with_name(table.name + ".parts"), ignore_errors=True)
    table.unlink(missing_ok=True)
    det = make_detector("clip", model=model, pretrained="none", image_embeddings=features, device="cpu")
    t0, c0, rss0 = time.perf_counter(), cpu_s(), rss_bytes()
    det.load()
    load = {"wall_s": round(time.perf_counter() - t0, 2), "cpu_s": round(cpu_s() - c0, 2),
            "labels": len(det.vocab), "prompts": sum(len(s) for s in det.vocab.synonyms)}
    t1, c1, rss1 = time.perf_counter(), cpu_s(), rss_bytes()
    result, counts = detect(views, det, table, progress=False)
    wall = time.perf_counter() - t1
    assert counts["computed"] == len(views), dict(counts)
    return {"views": len(views), "viewpoints": len({(s, v) for s, v, _ in views}),
            "torch_threads": torch.get_num_threads(),
            "model_load_and_text_tower": load,
            "label_wall_s": round(wall, 2), "label_cpu_s": round(cpu_s() - c1, 2),
            "views_per_s": round(len(views) / wall), "table_rows": len(result),
            "table_bytes": table.stat().st_size,
            "rss_before_load_bytes": rss0, "rss_after_load_bytes": rss1, "rss_at_end_bytes": rss_bytes(),
            "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
            "counts": {k: v for k, v in counts.items()}}


def in_child(*args) -> dict:
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(1) as pool:
        return pool.apply(label, args)


def main() -> None:
    from syfis.data.datadir import DataDir

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data-dir", type=Path, default=REPO.parent / "shared" / "data")
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "syfis-bench-clipfeat")
    ap.add_argument("--model", default="ViT-B-32", help="open_clip name or config .json (random weights)")
    ap.add_argument("--width", type=int, default=WIDTH, help="vector width: the model's embed width")
    ap.add_argument("--num", type=int, default=1_076_818)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    work = args.work
    work.mkdir(parents=True, exist_ok=True)
    data = DataDir.open(args.data_dir)
    result: dict = {"machine": {"cpus": os.cpu_count(), "load_avg_at_start": os.getloadavg()},
                    "targets": TARGETS, "model": f"{args.model} (random weights; the text tower's cost is "
                    "that of the real model)"}

    features = work / f"clip_views_{args.width}.tsv"
    if not features.is_file():
        result["feature_file"] = write_synthetic_features(data.connectivity_dir, features, args.width)
    else:
        result["feature_file"] = {"bytes": features.stat().st_size, "reused": True}

    result["label_r2r_train_views"] = in_child("train", args.data_dir, features, args.model,
                                               work / "train_views.parquet")
    print(json.dumps(result["label_r2r_train_views"]), flush=True)
    table_all = work / "all_views.parquet"
    result["label_all_views"] = in_child("all", args.data_dir, features, args.model, table_all)
    print(json.dumps(result["label_all_views"]), flush=True)

    paths = work / f"aug_paths_{args.num}.json"
    if not paths.is_file():
        result["paths_generation"] = timed(syfis("paths", "--num", str(args.num), "--data-dir",
                                                 str(args.data_dir), "--out", str(paths)), work / "paths.log")
    clip = ["--detector", "clip", "--image-embeddings", str(features), "--clip-model", args.model,
            "--clip-pretrained", "none"]
    runs = {}
    out = work / "build_aug"
    shutil.rmtree(out, ignore_errors=True)
    cmd = syfis("build", "--split", "aug", "--trajectories", str(paths), "--data-dir", str(args.data_dir),
                *clip, "--landmark-table", str(table_all), "--out", str(out), "--workers", str(args.workers))
    name = f"aug_{args.num}_from_all_views_table"
    runs[name] = measured(cmd, work / "build_aug.log", out, "aug", args.workers)
    out = work / "build_train"
    shutil.rmtree(out, ignore_errors=True)
    cmd = syfis("build", "--split", "train", "--data-dir", str(args.data_dir), *clip, "--out", str(out),
                "--workers", str(args.workers))
    runs["r2r_train_done_when_command"] = measured(cmd, work / "build_train.log", out, "train", args.workers)
    for run in runs.values():
        run["steps_per_wall_s"] = round(run["steps"] / run["wall_s"])
    result["builds"] = runs
    result["machine"]["load_avg_at_end"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: {m: v[m] for m in ("wall_s", "cpu_s", "rows", "steps", "dropped_steps")}
                      for k, v in runs.items()}, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
