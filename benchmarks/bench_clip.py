"""Throughput of the clip landmark detector versus the bare image-tower forward of the same model.

For each model (a tiny ViT and ViT-B-32, both with random weights: no download needed) it measures
  * bare:     ``model.encode_image`` on ready-made tensors, batch after batch (the ceiling);
  * pipeline: ``syfis.landmarks.detect`` over a folder of 640×480 JPEG views — decoding and
              preprocessing in DataLoader workers, the forward, scoring against the vocabulary, and
              writing the landmark table (model loading and text embedding are excluded: once per run),
              with the standard full-size decode and with ``--fast-decode`` (JPEG draft mode);
at the same batch size, and writes views/s and their ratio to benchmarks/results/clip.json, with the
CPU seconds per view of both (process + DataLoader workers): on a shared machine wall-clock ratios are
as noisy as its load, while ``cpu_ratio`` = bare / pipeline CPU time shows the pipeline's own overhead.
The target is pipeline ≥ 90 % of bare.

    nice -n 10 python benchmarks/bench_clip.py [--views 64] [--batch-size 32] [--workers 0 2]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

TINY = {"embed_dim": 32,
        "vision_cfg": {"image_size": 32, "layers": 1, "width": 32, "head_width": 16, "patch_size": 8},
        "text_cfg": {"context_length": 16, "vocab_size": 49408, "width": 32, "heads": 2, "layers": 1}}
RESULTS = Path(__file__).resolve().parent / "results" / "clip.json"


def make_views(root: Path, n: int) -> list[tuple[str, str, int]]:
    """n smooth random 640×480 JPEGs laid out as <scan>/<viewpoint>/<ix>.jpg (JPEG size like real views)."""
    from PIL import Image

    rng = np.random.default_rng(0)
    keys = []
    for i in range(n):
        vp, ix = f"vp{i // 36:03d}", i % 36
        folder = root / "bench" / vp
        folder.mkdir(parents=True, exist_ok=True)
        small = rng.integers(0, 255, (30, 40, 3), dtype=np.uint8)
        Image.fromarray(small).resize((640, 480), Image.BICUBIC).save(folder / f"{ix}.jpg", quality=90)
        keys.append(("bench", vp, ix))
    return keys


def cpu_seconds() -> float:
    """CPU time of this process and of its finished children (the DataLoader workers)."""
    import resource

    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def bare_forward(model, image_size: int, n: int, batch_size: int) -> tuple[float, float]:
    """(views/s, CPU seconds per view)."""
    import torch

    x = torch.randn(batch_size, 3, image_size, image_size)
    with torch.inference_mode():
        model.encode_image(x[:2])  # warm-up
        start, cpu = time.perf_counter(), cpu_seconds()
        done = 0
        while done < n:
            b = min(batch_size, n - done)
            model.encode_image(x[:b])
            done += b
    return n / (time.perf_counter() - start), (cpu_seconds() - cpu) / n


def pipeline(detector, keys, batch_size: int, workers: int) -> tuple[float, float]:
    """(views/s, CPU seconds per view) of a detect run over ``keys`` into a fresh table."""
    from syfis.landmarks import detect

    with tempfile.TemporaryDirectory() as tmp:
        detect(keys[:2], detector, Path(tmp) / "warm.parquet", batch_size=2, workers=0, progress=False)
        start, cpu = time.perf_counter(), cpu_seconds()
        _, counts = detect(keys, detector, Path(tmp) / "t.parquet", batch_size=batch_size, workers=workers,
                           progress=False)
        elapsed, used = time.perf_counter() - start, cpu_seconds() - cpu
    assert counts["computed"] == len(keys), dict(counts)
    return len(keys) / elapsed, used / len(keys)


def main() -> None:
    import open_clip
    import torch

    from syfis.landmarks import make_detector
    from syfis.landmarks.clip import default_vocabulary_path

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--views", type=int, default=64)
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 2])
    parser.add_argument("--models", default="tiny,ViT-B-32")
    args = parser.parse_args()

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        keys = make_views(tmp / "views", args.views)
        config = tmp / "syfis-bench-tiny.json"
        config.write_text(json.dumps(TINY))
        for name in args.models.split(","):
            model_arg = str(config) if name == "tiny" else name
            det = make_detector("clip", model=model_arg, pretrained="none", vocab=default_vocabulary_path(),
                                views=tmp / "views", device="cpu")
            t0 = time.perf_counter()
            det.load()
            load_s = time.perf_counter() - t0
            n = args.views if name != "tiny" else args.views * 4
            size = det.model.visual.image_size[0]
            # Bare and pipeline runs alternate, so a change in the machine's load hits both alike.
            bare_runs, piped = [], {}
            for workers in args.workers:
                for fast in (False, True):
                    bare_runs.append(bare_forward(det.model, size, n, args.batch_size))
                    det.fast_decode = fast
                    piped[(workers, fast)] = pipeline(det, keys, args.batch_size, workers)
            bare = float(np.median([r[0] for r in bare_runs]))
            bare_cpu = float(np.median([r[1] for r in bare_runs]))
            rows.append({"model": name, "weights": "random (pretrained=None)", "batch_size": args.batch_size,
                         "views": len(keys), "vocabulary": len(det.vocab),
                         "load_and_text_s": round(load_s, 2),
                         "bare_encode_image_views_per_s": round(bare, 2),
                         "bare_runs_views_per_s": [round(r[0], 2) for r in bare_runs],
                         "bare_cpu_s_per_view": round(bare_cpu, 4),
                         "pipeline": [{"workers": w, "decode": "jpeg-draft" if fast else "full",
                                       "views_per_s": round(v, 2), "ratio": round(v / bare, 3),
                                       "cpu_s_per_view": round(c, 4), "cpu_ratio": round(bare_cpu / c, 3)}
                                      for (w, fast), (v, c) in piped.items()]})
            print(json.dumps(rows[-1]))
    result = {"benchmark": "clip landmark detector: pipeline vs bare encode_image", "target_ratio": 0.9,
              "machine": {"cpu_count": os.cpu_count(), "torch_threads": torch.get_num_threads(),
                          "load_average_at_start": os.getloadavg(), "platform": platform.platform(),
                          "torch": torch.__version__, "open_clip": open_clip.__version__},
              "results": rows}
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
