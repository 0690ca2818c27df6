"""CPU cost of the translator row against the baseline row (issue 26, item 3), in one process.

Both agents start from the same stage-1 checkpoint (the baseline without translator; the translator row
with ``--translator`` and the ablation's ``full`` settings) and are built, trained and evaluated by the
code ``train-agent`` runs (``NavigationLoss``, AdamW, ``evaluate``). Rounds alternate baseline /
translator so that the shared machine's load falls on both alike; each round times ``--iters`` training
iterations and one evaluation on ``--eval-episodes`` held-out instructions, in CPU seconds of this
process (``time.process_time``, one torch thread). ``--profile`` also prints the translator row's
cProfile top functions. A run's CPU is then estimated for the ablation's shape (``--run-iters``
iterations, one evaluation every ``--run-eval-every``)::

    python benchmarks/bench_translator_speed.py --data-dir aw --stage1 $WORK/stage1/latest.pt \
        --translator $WORK/translator/checkpoint.pt --label after
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_agent_ablation import RESULTS, SPLIT, write_json  # noqa: E402

from syfis.agent.checkpoint import load_pretrained_translator, load_pretrained_weights  # noqa: E402
from syfis.agent.config import load_config  # noqa: E402
from syfis.agent.evaluate import default_features, evaluate  # noqa: E402
from syfis.agent.model import NavigationAgent  # noqa: E402
from syfis.agent.rollout import EpisodeEncoder  # noqa: E402
from syfis.agent.train import NavigationLoss, batch_indices, parameter_groups  # noqa: E402
from syfis.data.datadir import DataDir  # noqa: E402
from syfis.features.stores import open_features  # noqa: E402
from syfis.navigation.env import NavEnv  # noqa: E402
from syfis.navigation.episodes import SkipReport, load_split  # noqa: E402
from syfis.runtime.checkpointing import read_weights  # noqa: E402
from syfis.runtime.distributed import Dist  # noqa: E402
from syfis.text.tokenizer import tokenizer_from_dict  # noqa: E402


class Row:
    """One agent as train-agent builds it, with its optimizer, ready to time."""

    def __init__(self, args, translator: bool, data) -> None:
        over = {**SPLIT, "sig_weight": 1.0} if translator else {"use_translator": False}
        self.config = load_config("small", seed=0, rl_weight=0.0, lr=5e-4, **over)
        raw = read_weights(Path(args.stage1), "", "stage 1")
        tokenizer = tokenizer_from_dict(raw["tokenizer"])
        model_translator = None
        if translator:
            model_translator, _, tokenizer = load_pretrained_translator(args.translator)
        self.agent = NavigationAgent(self.config, len(tokenizer), data.features.dim + self.config.angle_dim,
                                     model_translator)
        load_pretrained_weights(self.agent, Path(args.stage1), tokenizer, strict=True, report=lambda s: None,
                                raw=raw)
        self.optimizer = torch.optim.AdamW(parameter_groups(self.agent), lr=self.config.lr, weight_decay=0)
        self.loss = NavigationLoss(self.agent)
        self.encoder = EpisodeEncoder(tokenizer, self.config.max_instr_len)
        self.iteration = 0

    def train(self, data, iters: int) -> float:
        t0 = time.process_time()
        for _ in range(iters):
            self.agent.train()
            idx = batch_indices(len(data.train), self.iteration, self.config.batch_size, Dist(), 0)
            loss, _ = self.loss(data.env, [data.train[i] for i in idx], self.encoder, torch.device("cpu"))
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self.agent.parameters(), self.config.grad_clip)
            self.optimizer.step()
            self.iteration += 1
        return (time.process_time() - t0) / iters

    def evaluate(self, data) -> float:
        t0 = time.process_time()
        evaluate(self.agent, data.val, data.env, self.encoder, self.config.batch_size, torch.device("cpu"))
        return time.process_time() - t0


class Data:
    def __init__(self, data_dir: str, eval_episodes: int) -> None:
        d = DataDir.open(data_dir)
        graphs = d.graphs()
        self.features = open_features(default_features(d))
        self.train = load_split(d, "train", self.features, SkipReport(), graphs)
        self.val = load_split(d, "val_unseen", self.features, SkipReport(), graphs)[:eval_episodes]
        self.env = NavEnv(graphs, self.features, 15)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--data-dir", required=True)
    p.add_argument("--stage1", required=True)
    p.add_argument("--translator", required=True)
    p.add_argument("--iters", type=int, default=15, help="timed training iterations per round")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--eval-episodes", type=int, default=160)
    p.add_argument("--run-iters", type=int, default=600)
    p.add_argument("--run-eval-every", type=int, default=50)
    p.add_argument("--run-eval-episodes", type=int, default=480)
    p.add_argument("--label", required=True, help="e.g. before / after: the key in the JSON")
    p.add_argument("--profile", action="store_true")
    p.add_argument("--out", default=str(RESULTS / "translator_speed.json"))
    args = p.parse_args()
    torch.set_num_threads(1)
    data = Data(args.data_dir, args.eval_episodes)
    rows = {"baseline": Row(args, False, data), "translator": Row(args, True, data)}
    for row in rows.values():  # warm-up: first-call allocations and caches
        row.train(data, 2)
    path = Path(args.out)
    doc = json.loads(path.read_text()) if path.exists() else {"what": __doc__.split("::")[0].strip()}
    earlier = doc.get(args.label, {})  # rounds of earlier invocations (alternating code versions) add up
    timings = {k: {m: list(earlier.get(k, {}).get(m, [])) for m in ("iter_cpu_s", "eval_cpu_s")}
               for k in rows}
    for _ in range(args.rounds):
        for name, row in rows.items():
            timings[name]["iter_cpu_s"].append(row.train(data, args.iters))
            timings[name]["eval_cpu_s"].append(row.evaluate(data))
    out = {}
    evals = args.run_iters // args.run_eval_every
    for name, t in timings.items():
        it = sorted(t["iter_cpu_s"])[len(t["iter_cpu_s"]) // 2]
        ev = sorted(t["eval_cpu_s"])[len(t["eval_cpu_s"]) // 2] * args.run_eval_episodes / args.eval_episodes
        out[name] = {**t, "median_iter_cpu_s": it, "eval_cpu_s_per_480": ev,
                     "run_cpu_s_estimate": args.run_iters * it + evals * ev}
    ratio = out["translator"]["run_cpu_s_estimate"] / out["baseline"]["run_cpu_s_estimate"]
    out["ratio_translator_to_baseline"] = ratio
    out["iter_ratio"] = out["translator"]["median_iter_cpu_s"] / out["baseline"]["median_iter_cpu_s"]
    print(json.dumps({k: v for k, v in out.items()}, indent=1))
    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        rows["translator"].train(data, args.iters)
        rows["translator"].evaluate(data)
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(25)
    doc[args.label] = {"args": {k: v for k, v in vars(args).items() if k not in ("stage1", "translator")},
                       "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), **out}
    write_json(path, doc)


if __name__ == "__main__":
    main()
