"""R4R and R2R-Last: derivation speed and counts on real R2R, and tiny agent runs on all three benchmarks.

``derive``: ``syfis derive r4r`` / ``r2r-last`` on a data dir with the real R2R splits (default
../shared/data), timed, with the counts; writes ``benchmarks/results/derived.json``.

``agents``: the small agent (no translator, imitation only) trained briefly on the sample world's R2R,
R4R and R2R-Last train files and evaluated on their val_unseen files; writes
``benchmarks/results/derived_agents.json``. A tiny CPU run, not a result to compare with the paper.

    nice -n 10 python benchmarks/bench_derived.py derive --data-dir ../shared/data
    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/bench_derived.py agents --iters 150
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
NOTE = "timed on a shared 2-core CPU with other jobs running (nice); expect faster on an idle machine"


def derive(args: argparse.Namespace) -> dict:
    from syfis.data.datadir import DataDir
    from syfis.derive.r2r_last import derive_r2r_last
    from syfis.derive.r4r import derive_r4r, dump_r4r, read_r2r_for_r4r
    from syfis.io.jsonio import read_json

    data = DataDir.open(args.data_dir)
    graphs = data.graphs()
    out: dict = {"note": NOTE, "python": platform.python_version(), "r4r": {}, "r2r_last": {}}
    for split in ("train", "val_seen", "val_unseen"):
        t0 = time.perf_counter()
        result = derive_r4r(read_r2r_for_r4r(data.r2r_file(split), graphs), graphs)
        seconds = time.perf_counter() - t0
        text = dump_r4r(result.records)
        out["r4r"][split] = {**result.summary(), "seconds": round(seconds, 2),
                             "file_mb": round(len(text) / 1e6, 1)}
        recs = derive_r2r_last(read_json(data.r2r_file(split)))
        texts = [t for r in recs for t in r["instructions"]]
        out["r2r_last"][split] = {
            "instructions": len(texts),
            "last_sentence_under_3_words": sum(len(t.split()) < 3 for t in texts),
            "mean_words": round(sum(len(t.split()) for t in texts) / len(texts), 2),
        }
        print(split, out["r4r"][split], out["r2r_last"][split], flush=True)
    return out


def agents(args: argparse.Namespace) -> dict:
    import torch

    from syfis.agent.config import load_config
    from syfis.agent.evaluate import evaluate_checkpoint
    from syfis.agent.train import TrainSetup, train
    from syfis.sample import default_sample_world

    torch.set_num_threads(1)
    data = default_sample_world(features=True)
    out: dict = {"note": NOTE + "; tiny runs of the small preset, not comparable with the paper",
                 "iters": args.iters, "preset": "small", "translator": False, "runs": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for dataset in ("r2r", "r4r", "r2r-last"):
            config = load_config("small", dataset=dataset, iters=args.iters, eval_every=0,
                                 checkpoint_every=args.iters, use_translator=False)
            run = Path(tmp) / dataset
            t0 = time.perf_counter()
            summary = train(config, TrainSetup(data.root, run), progress=False)
            seconds = time.perf_counter() - t0
            metrics, _, _ = evaluate_checkpoint(run / "latest.pt", data.root, "val_unseen")
            out["runs"][dataset] = {
                "train_instructions": summary["train_episodes"],
                "max_actions": config.max_actions,
                "ss_weight": config.ss_weight,
                "train_seconds": round(seconds, 1),
                "val_unseen": {k: round(v, 4) for k, v in metrics.items()},
            }
            print(dataset, out["runs"][dataset], flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    sub = parser.add_subparsers(dest="what", required=True)
    d = sub.add_parser("derive")
    d.add_argument("--data-dir", default=str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    a = sub.add_parser("agents")
    a.add_argument("--iters", type=int, default=150)
    args = parser.parse_args()
    result = derive(args) if args.what == "derive" else agents(args)
    RESULTS.mkdir(exist_ok=True)
    name = "derived.json" if args.what == "derive" else "derived_agents.json"
    (RESULTS / name).write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
