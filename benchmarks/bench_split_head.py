"""Does the Sub-instruction Split head learn? Its BCE on held-out steps against what needs no model.

For each agent checkpoint (with a translator): the teacher-forced pass of ``syfis.agent.split_stats`` over
the held-out split gives the head's BCE (``ss``) and the constant predictor's (``ss_prior``); the same
pass over the train split fits lookups (token position × path progress, each alone) scored on the
held-out tokens. Writes ``benchmarks/results/split_head.json``::

    python benchmarks/bench_split_head.py --data-dir sw RUN/latest.pt [RUN2/latest.pt ...]
"""

from __future__ import annotations

import argparse
import math
import resource
from pathlib import Path

import torch

from syfis.agent.checkpoint import build_agent, load_checkpoint
from syfis.agent.evaluate import default_features
from syfis.agent.rollout import EpisodeEncoder
from syfis.agent.split_stats import lookup_bce, split_tokens
from syfis.data.datadir import DataDir
from syfis.features.stores import open_features
from syfis.io.jsonio import dumps_finite
from syfis.navigation.env import NavEnv
from syfis.navigation.episodes import SkipReport, load_split

RESULTS = Path(__file__).resolve().parent / "results"


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def measure(ckpt_path: Path, data_dir: Path, split: str) -> dict:
    ckpt = load_checkpoint(ckpt_path)
    agent, tokenizer, _ = build_agent(ckpt, str(ckpt_path))
    if agent.translator is None:
        raise SystemExit(f"{ckpt_path}: this agent has no translator, so no split head to measure")
    c = agent.config
    data = DataDir.open(data_dir)
    graphs = data.graphs()
    features = open_features(default_features(data))
    env = NavEnv(graphs, features, c.max_actions)
    encoder = EpisodeEncoder(tokenizer, c.max_instr_len)
    device = torch.device("cpu")
    def tokens(name: str):
        return split_tokens(agent, env, load_split(data, name, features, SkipReport(), graphs), encoder, 64,
                            device)

    cut, fit = tokens(split), tokens("train")
    return {
        "checkpoint": ckpt_path.name, "run": ckpt_path.parent.name, "split": split,
        "tokens": len(cut.target), "span_rate": float(cut.target.mean()),
        "ss": cut.head_bce(), "ss_prior": cut.prior_bce(),
        "lookup_position_x_progress": lookup_bce(fit, cut),
        "lookup_position": lookup_bce(fit, cut, by=("position",)),
        "lookup_progress": lookup_bce(fit, cut, by=("progress",)),
        "train_ss": fit.head_bce(), "train_ss_prior": fit.prior_bce(),
        "train_lookup_position_x_progress_in_sample": lookup_bce(fit, fit, smoothing=0.0),
    }


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("checkpoints", nargs="+", type=Path)
    p.add_argument("--data-dir", type=Path, required=True)
    p.add_argument("--split", default="val_seen",
                   help="held-out steps with FG alignments (the sample world: train, val_seen)")
    p.add_argument("--out", type=Path, default=RESULTS / "split_head.json")
    p.add_argument("--note", default="", help="what the checkpoints are (stored in the JSON)")
    args = p.parse_args()
    torch.set_num_threads(1)
    rows = []
    for path in args.checkpoints:
        t0 = _cpu()
        row = measure(path, args.data_dir, args.split)
        row["cpu_s"] = round(_cpu() - t0, 1)
        rows.append(row)
        print(f"{row['run']}: {args.split} ss {row['ss']:.3f} prior {row['ss_prior']:.3f} lookup pos×prog "
              f"{row['lookup_position_x_progress']:.3f} (pos {row['lookup_position']:.3f}, prog "
              f"{row['lookup_progress']:.3f}); train ss {row['train_ss']:.3f} "
              f"prior {row['train_ss_prior']:.3f}",
              flush=True)
    keys = ("ss", "ss_prior", "lookup_position_x_progress", "lookup_position", "lookup_progress")
    mean = {k: sum(r[k] for r in rows) / len(rows) for k in keys}
    se = {k: (math.sqrt(sum((r[k] - mean[k]) ** 2 for r in rows) / (len(rows) - 1) / len(rows))
              if len(rows) > 1 else float("nan")) for k in keys}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(dumps_finite({
        "what": "split head BCE on held-out teacher-forced steps vs the constant predictor and position × "
                "progress lookups fitted on the train split's steps (nats per live token)",
        "note": args.note, "split": args.split, "mean": mean, "se": se, "runs": rows}, indent=1) + "\n")
    print("mean", {k: round(v, 3) for k, v in mean.items()})


if __name__ == "__main__":
    main()
