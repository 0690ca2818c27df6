"""Sample-world build time (target: the default world, no images, in about 3 s) and size.

Builds the default world ``--repeats`` times into temporary folders and records wall and CPU time
(CPU time is what the target means on a shared machine), the counts of what it wrote, and the time
per view image and the feature file size on a one-house world. Writes
``benchmarks/results/sample_world.json``.

    nice -n 10 python benchmarks/bench_sample_world.py --repeats 3
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def _cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _timed(fn):
    wall, cpu = time.perf_counter(), _cpu()
    out = fn()
    return out, time.perf_counter() - wall, _cpu() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    from syfis.sample import build_sample_world

    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            world, wall, cpu = _timed(lambda k=k: build_sample_world(Path(tmp) / f"w{k}"))
            runs.append({"wall_s": round(wall, 3), "cpu_s": round(cpu, 3)})
        files = [p for p in world.root.rglob("*") if p.is_file()]
        graphs = world.graphs()
        counts = {
            "houses": len(graphs.scans()),
            "included_viewpoints": sum(len(graphs[s].viewpoints) for s in graphs.scans()),
            "episodes": {s: len(json.loads(world.r2r_file(s).read_text())) for s in world.splits()},
            "files": len(files),
            "bytes": sum(p.stat().st_size for p in files),
        }
        small = dict(num_train_houses=1, num_unseen_houses=1, num_test_houses=0, paths_per_house=2)
        base, _, base_cpu = _timed(lambda: build_sample_world(Path(tmp) / "base", **small))
        full, _, full_cpu = _timed(lambda: build_sample_world(Path(tmp) / "full", images=True, features=True,
                                                               **small))
        n_images = len(list((full.root / "views").rglob("*.png")))
        feature_bytes = (full.root / "features" / "sample_features.h5").stat().st_size
    result = {
        "benchmark": "sample world build (default config, no images)",
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "load_avg_1m": round(os.getloadavg()[0], 2)},
        "runs": runs,
        "best_cpu_s": min(r["cpu_s"] for r in runs),
        "best_wall_s": min(r["wall_s"] for r in runs),
        "default_world": counts,
        "images_and_features_on_2_houses": {
            "images": n_images,
            "extra_cpu_s": round(full_cpu - base_cpu, 2),
            "cpu_ms_per_image_incl_features": round(1000 * (full_cpu - base_cpu) / n_images, 2),
            "feature_file_bytes_d512": feature_bytes,
        },
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "sample_world.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
