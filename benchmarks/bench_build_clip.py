"""`syfis build` from an all-views CLIP landmark table: every step a row (issue 21, "CLIP-labelled builds").

Not a test: run on demand. Its builds run under `nice -n 10` already (see bench_build.py).

    python benchmarks/bench_build_clip.py --paths AUG_PATHS.json [--data-dir ../shared/data]
                                          [--work /tmp/syfis-bench-buildclip] [--baseline-commit REV]
                                          [--repeats 2] [--workers 2]

1. writes (once, cached under ``--work``) a synthetic landmark table with the shape of the CLIP
   detector's all-views output: every view of the warm REVERIE all-views table's 380,412 views, top-5
   labels of the 460-label CLIP vocabulary (``vocab/landmarks.txt``) with softmax(cos / τ)
   probabilities, τ = 0.01 — the detector's formula (:mod:`syfis.landmarks.clip`) applied to seeded
   random unit vectors, since no real CLIP weights or view features can be had here. A view's vector
   is its viewpoint's vector plus its own noise, so that the views of one viewpoint share some labels
   (as a room's views do), which keeps the hard-negative pool (T ∩ O) from being empty.
   ``syfis landmarks --detector clip`` on random features would give the same shape after ~2 CPU
   minutes of text tower; writing the table directly takes seconds and is deterministic;
2. times ``syfis build --split aug --landmark-table TABLE --trajectories PATHS --workers 2`` with this
   code and, with ``--baseline-commit``, with that commit's code from its own copy, alternating
   (this, before, this, …): wall, CPU (user + sys of the process tree), the largest process's peak
   RSS, the PSS summed over the tree, and the pipeline's stage profile (meta/info.json);
3. checks that both codes wrote the same rows: every shard file's sha256 (``same_files``) and, when
   the files differ, the shards' tables (``pyarrow.Table.equals``);
4. with ``--clip-checkpoint CKPT --image-embeddings FILE``, times the issue's form of the build instead:
   ``--detector clip --clip-pretrained CKPT --image-embeddings FILE`` on a copy of the table stamped with
   that model's detector id, so every view is cached and nothing is recomputed (the first run of this
   code fills the model-identity cache beside the table, the later ones read it).

Results: benchmarks/results/build_clip.json.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_build import baseline, baseline_src, measured, syfis  # noqa: E402  (shared measurements)

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results" / "build_clip.json"
TARGETS = {"wall_s": 30.0, "largest_process_bytes": 1 << 30}
WIDTH = 512  # ViT-B-32's joint embedding width
VIEWPOINT_WEIGHT = 0.8  # share of a view's vector that comes from its viewpoint (label overlap in a room)
SCORE_ROWS = 8192


def clip_shaped_table(views_from: Path, target: Path, seed: int = 0) -> None:
    """The CLIP detector's all-views table, from seeded random view and label vectors (see the module doc)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from syfis.landmarks.clip import DEFAULT_PROMPT, DEFAULT_TAU, DEFAULT_TOP_K, default_vocabulary_path
    from syfis.landmarks.table import table_schema
    from syfis.landmarks.vocabulary import read_vocabulary

    vocab = read_vocabulary(default_vocabulary_path())
    keys = pq.read_table(views_from, columns=["scan", "viewpoint", "ix"]).sort_by(
        [("scan", "ascending"), ("viewpoint", "ascending"), ("ix", "ascending")])
    rng = np.random.default_rng(seed)
    text = rng.standard_normal((len(vocab), WIDTH), dtype=np.float32)
    text /= np.linalg.norm(text, axis=1, keepdims=True)
    pair = pa.compute.binary_join_element_wise(keys.column("scan"), keys.column("viewpoint"), "/")
    vp_code = pa.compute.dictionary_encode(pair).combine_chunks().indices.to_numpy()
    vp_vectors = rng.standard_normal((int(vp_code.max()) + 1, WIDTH), dtype=np.float32)
    labels, scores = [], []
    for start in range(0, keys.num_rows, SCORE_ROWS):
        codes = vp_code[start:start + SCORE_ROWS]
        b = VIEWPOINT_WEIGHT * vp_vectors[codes] + (1 - VIEWPOINT_WEIGHT) * rng.standard_normal(
            (len(codes), WIDTH), dtype=np.float32)
        b /= np.linalg.norm(b, axis=1, keepdims=True)
        logits = (b @ text.T) / DEFAULT_TAU
        probs = np.exp(logits - logits.max(axis=1, keepdims=True))
        probs /= probs.sum(axis=1, keepdims=True)
        top = np.argsort(-probs, axis=1, kind="stable")[:, :DEFAULT_TOP_K]
        labels.append(top)
        scores.append(np.take_along_axis(probs, top, axis=1).astype(np.float32))
    top, prob = np.concatenate(labels), np.concatenate(scores)
    offsets = pa.array(np.arange(0, top.size + 1, DEFAULT_TOP_K, dtype=np.int32))
    names = pa.array(vocab.labels, pa.string()).take(pa.array(top.reshape(-1)))
    detector_id = {"detector": "clip", "model": "ViT-B-32", "model_config": "synthetic",
                   "weights": f"benchmark-random-seed{seed}", "vocabulary": vocab.digest(),
                   "vocabulary_size": len(vocab), "prompt": DEFAULT_PROMPT, "k": DEFAULT_TOP_K,
                   "tau": DEFAULT_TAU}
    table = pa.Table.from_arrays(
        [keys.column("scan"), keys.column("viewpoint"), keys.column("ix"),
         pa.ListArray.from_arrays(offsets, names),
         pa.ListArray.from_arrays(offsets, pa.array(prob.reshape(-1)))],
        schema=table_schema(detector_id))
    target.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, target, compression="zstd")


def table_summary(path: Path) -> dict:
    """Views, labels per view, distinct labels and the median top-1 score of a landmark table."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    data = pq.read_table(path)
    labels = data.column("labels").combine_chunks()
    top1 = pc.list_element(data.column("scores"), 0)
    return {"views": data.num_rows, "labels_per_view": sorted(set(pc.list_value_length(labels).to_pylist())),
            "labels_used": len(pc.unique(labels.flatten())),
            "top1_score_median": round(float(pc.approximate_median(top1).as_py()), 4),
            "bytes": path.stat().st_size}


def stamped_for_detector(table: Path, checkpoint: Path, embeddings: Path, work: Path) -> Path:
    """A copy of ``table`` carrying the clip detector id of ViT-B-32 with ``checkpoint``, so that a
    ``--detector clip`` build finds every view cached. Its spec cache (``.labels``) starts empty: the
    first run of this code resolves the model with open_clip and caches it, later runs read it.

    Done in a spawned process: this one must not import torch. A build started from a process holding
    ~1 GB would report that as its own peak — Linux keeps the forked image's high-water RSS in the
    child's ``ru_maxrss`` across ``exec``.
    """
    import multiprocessing

    target = work / "clip-detector" / "landmarks" / "clip.parquet"
    shutil.rmtree(target.parent, ignore_errors=True)
    target.parent.mkdir(parents=True)
    child = multiprocessing.get_context("spawn").Process(target=_stamp, args=(table, checkpoint, embeddings,
                                                                             target))
    child.start()
    child.join()
    if child.exitcode != 0:
        raise SystemExit(f"stamping {target} with the clip detector id failed (exit {child.exitcode})")
    return target


def _stamp(table: Path, checkpoint: Path, embeddings: Path, target: Path) -> None:
    import pyarrow.parquet as pq

    from syfis.landmarks.clip import ClipDetector
    from syfis.landmarks.table import table_schema

    detector = ClipDetector(model="ViT-B-32", pretrained=str(checkpoint), image_embeddings=embeddings,
                            device="cpu")
    data = pq.read_table(table)
    pq.write_table(data.replace_schema_metadata(table_schema(detector.detector_id).metadata), target,
                   compression="zstd")


def same_rows(a: Path, b: Path) -> bool:
    """Whether two outputs' shards hold equal tables (file by file), compared in a spawned process: the
    tables would leave this one at ~1 GB, which every later build would report as its own peak (see
    :func:`stamped_for_detector`)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(_same_rows, a, b).result()


def _same_rows(a: Path, b: Path) -> bool:
    import pyarrow.parquet as pq

    files_a, files_b = sorted((a / "data").glob("*.parquet")), sorted((b / "data").glob("*.parquet"))
    if [f.name for f in files_a] != [f.name for f in files_b]:
        return False
    return all(pq.read_table(x).equals(pq.read_table(y)) for x, y in zip(files_a, files_b, strict=True))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--paths", type=Path, required=True, help="a `syfis paths` file (1,076,818 trajectories)")
    ap.add_argument("--data-dir", type=Path, default=REPO.parent / "shared" / "data")
    ap.add_argument("--views-from", type=Path, default=None,
                    help="an all-views landmark table whose views the CLIP table covers (default: make "
                         "one with the annotations detector, `syfis landmarks --all-views`)")
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "syfis-bench-buildclip")
    ap.add_argument("--baseline-commit", default=None)
    ap.add_argument("--repeats", type=int, default=2, help="runs of this code (the before code: one fewer)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep-outputs", action="store_true", help="keep each run's output folder")
    ap.add_argument("--clip-checkpoint", type=Path, default=None,
                    help="with --image-embeddings: time the issue's form, `--detector clip "
                         "--clip-pretrained CHECKPOINT --image-embeddings FILE`, on a table stamped with "
                         "that model's detector id (every view cached, nothing recomputed)")
    ap.add_argument("--image-embeddings", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=RESULTS, help="(the issue's --detector clip form: "
                    "benchmarks/results/build_clip_detector.json)")
    args = ap.parse_args()
    work = args.work
    work.mkdir(parents=True, exist_ok=True)
    data = ["--data-dir", str(args.data_dir)]
    result: dict = {"machine": {"cpus": os.cpu_count(), "load_avg_at_start": os.getloadavg()},
                    "targets": TARGETS, "workers": args.workers}
    views_from = args.views_from or work / "warm" / "landmarks" / "annotations.parquet"
    if not views_from.is_file():
        import subprocess

        subprocess.run(syfis("landmarks", "--detector", "annotations", "--all-views", *data,
                             "--table", str(views_from)), check=True)
    table = work / "clip" / "landmarks" / "clip.parquet"
    if not table.is_file():
        clip_shaped_table(views_from, table)
    result["table"] = table_summary(table)
    detector: list[str] = []
    if args.clip_checkpoint is not None:
        table = stamped_for_detector(table, args.clip_checkpoint, args.image_embeddings, work)
        detector = ["--detector", "clip", "--clip-model", "ViT-B-32", "--clip-pretrained",
                    str(args.clip_checkpoint), "--image-embeddings", str(args.image_embeddings),
                    "--device", "cpu"]
        result["detector_form"] = " ".join(detector)
    src = baseline_src(args.baseline_commit, work) if args.baseline_commit else None
    order = []  # this, before, this2, before, ...: the before code between runs of this code
    for i in range(args.repeats):
        order.append("this" if i == 0 else f"this{i + 1}")
        if src is not None and (i < args.repeats - 1 or args.repeats == 1):
            order.append("before" if i == 0 else f"before{i + 1}")
    build = ["build", "--split", "aug", *data, "--landmark-table", str(table), "--trajectories",
             str(args.paths), "--workers", str(args.workers), *detector]
    runs: dict = {}
    for name in order:
        out = work / f"out-{name}"
        shutil.rmtree(out, ignore_errors=True)
        cmd = (baseline(src, *build, "--out", str(out)) if name.startswith("before")
               else syfis(*build, "--out", str(out)))
        runs[name] = measured(cmd, work / f"{name}.log", out, "aug", args.workers)
        print(name, {k: runs[name][k] for k in ("wall_s", "cpu_s", "peak_rss_largest_process_bytes",
                                                "peak_pss_process_tree_bytes", "rows", "load_avg_before")},
              flush=True)
        if name.startswith("before"):
            same = runs[name]["shards_sha256"] == runs["this"]["shards_sha256"]
            runs[name]["same_files_as_this_code"] = same
            if not runs[name]["same_files_as_this_code"]:
                runs[name]["same_rows_as_this_code"] = same_rows(out, work / "out-this")
        if not args.keep_outputs and name != "this":
            shutil.rmtree(out, ignore_errors=True)
    if not args.keep_outputs:
        shutil.rmtree(work / "out-this", ignore_errors=True)
    result["runs"] = runs
    result["machine"]["load_avg_at_end"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
