"""Translator pre-training speed at the paper's size (hidden 768, batch 16) on this machine.

Builds the sample world with features and its SyFiS train split in a temporary folder, then runs the
real training loop (``syfis.translator.train.train``) and reads its log: steps/s, and the share of each
step spent waiting for the data loader. Writes ``benchmarks/results/translator.json``.

    nice -n 10 python benchmarks/bench_translator.py [--steps 60] [--workers 0 1] [--device cpu]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results" / "translator.json"


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=60)
    p.add_argument("--warmup", type=int, default=10)
    p.add_argument("--workers", type=int, nargs="+", default=[0, 1])
    p.add_argument("--device", default="cpu")
    p.add_argument("--out", type=Path, default=RESULTS)
    args = p.parse_args()

    import torch

    from syfis.sample import build_sample_world
    from syfis.translator.config import load_config
    from syfis.translator.plot import read_log
    from syfis.translator.train import train

    results = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        world = build_sample_world(tmp / "world", features=True)
        subprocess.run([sys.executable, "-m", "syfis.cli.app", "build", "--split", "train", "--data-dir",
                        str(world.root), "--out", str(tmp / "syfis")], check=True, capture_output=True,
                       cwd=Path(__file__).resolve().parents[1])
        features = world.features_dir / "sample_features.h5"
        for workers in args.workers:
            config = load_config("paper", steps=args.warmup + args.steps, log_every=1, eval_every=0,
                                 checkpoint_every=0, num_workers=workers)
            run = tmp / f"run{workers}"
            start = time.perf_counter()
            train(tmp / "syfis", features, run, config=config, device=args.device, curve=False)
            wall = time.perf_counter() - start
            records = [r for r in read_log(run / "log.jsonl")[0] if r["step"] > args.warmup]
            step_s = sum(r["step_s"] for r in records) / len(records)
            data_s = sum(r["data_s"] for r in records) / len(records)
            ckpt = torch.load(run / "checkpoint.pt", weights_only=True)
            params = sum(t.numel() for t in ckpt["model"].values())
            results.append({
                "num_workers": workers,
                "steps_timed": len(records),
                "steps_per_s": round(1.0 / step_s, 3),
                "step_ms": round(1000 * step_s, 1),
                "data_wait_ms": round(1000 * data_s, 2),
                "data_loader_share": round(data_s / step_s, 4),
                "wall_s_including_setup": round(wall, 1),
                "parameters": params,
                "vocab_size": len(ckpt["vocab"]),
            })
            print(json.dumps(results[-1]))
    out = {
        "benchmark": "translator pre-training step (SIG + DSL, forward + backward + AdamW)",
        "config": {"preset": "paper", "hidden": 768, "embed": 300, "batch_size": 16, "feature_dim": 512,
                   "data": "sample world train split (syfis build), sample_features.h5"},
        "machine": {"cpu": _cpu_name(), "cores": os.cpu_count(), "torch": torch.__version__,
                    "torch_threads": torch.get_num_threads(), "device": args.device,
                    "note": "shared machine; other jobs were running"},
        "results": results,
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
