"""Agent benchmarks.

``speed``: training iterations/s of the paper-size agent (BERT-base Recurrent VLN-BERT + a 768-hidden
translator, batch 16, random weights) on the sample world; writes ``benchmarks/results/agent.json``.

``learning``: the done-when experiment on the sample world's held-out houses (val_unseen): a random walk,
and the small agent trained briefly on CPU with the instruction, with blanked instructions, and with /
without the pre-trained translator; writes ``benchmarks/results/agent_learning.json`` and ``.png``.

    nice -n 10 python benchmarks/bench_agent.py speed --iters 3
    nice -n 10 python benchmarks/bench_agent.py learning --iters 150 \
        --pretrained runs/base/latest.pt --translator runs/translator/checkpoint.pt
"""

from __future__ import annotations

import argparse
import json
import platform
import random
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def sample_world(data_dir: str | None):
    from syfis.data.datadir import DataDir

    if data_dir:
        return DataDir.open(data_dir)
    from syfis.sample import default_sample_world

    return default_sample_world(features=True)


def speed(args: argparse.Namespace) -> dict:
    import torch

    from syfis.agent.config import PRESETS
    from syfis.agent.evaluate import default_features
    from syfis.agent.model import NavigationAgent
    from syfis.agent.rollout import EpisodeEncoder
    from syfis.agent.train import NavigationLoss
    from syfis.features.stores import open_features
    from syfis.navigation.env import NavEnv
    from syfis.navigation.episodes import load_nav_episodes
    from syfis.text.tokenizer import WordTokenizer
    from syfis.translator.config import TranslatorConfig
    from syfis.translator.model import Translator, TranslatorShape

    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    data = sample_world(args.data_dir)
    graphs = data.graphs()
    features = open_features(default_features(data))
    episodes, _ = load_nav_episodes(data.r2r_file("train"), graphs, features, data.fgr2r_file("train"))
    tokenizer = WordTokenizer.build([ep.instruction for ep in episodes])
    config = PRESETS["paper"].override(batch_size=args.batch_size)
    translator = Translator(TranslatorConfig(), TranslatorShape(len(tokenizer), features.dim, text_dim=768))
    agent = NavigationAgent(config, len(tokenizer), features.dim + config.angle_dim, translator)
    encoder = EpisodeEncoder(tokenizer, config.max_instr_len)
    env = NavEnv(graphs, features, config.max_actions)
    loss_module = NavigationLoss(agent)
    optimizer = torch.optim.AdamW(agent.parameters(), lr=config.lr)
    device = torch.device("cpu")
    rng = random.Random(0)
    times = []
    for it in range(args.warmup + args.iters):
        batch = rng.sample(episodes, config.batch_size)
        t0 = time.perf_counter()
        loss, _ = loss_module(env, batch, encoder, device)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if it >= args.warmup:
            times.append(time.perf_counter() - t0)
    mean = sum(times) / len(times)
    return {
        "benchmark": "agent training iterations/s (IL + A2C + SIG + SS; one iteration = a teacher-forced "
                     "and a sampled rollout of the batch, then one AdamW step)",
        "model": "Recurrent VLN-BERT, BERT-base (hidden 768, 12 heads, 9 language + 4 cross-modal layers) + "
                 "translator (hidden 768), random weights",
        "parameters": agent.num_parameters(),
        "batch_size": config.batch_size,
        "feature_dim": features.dim,
        "data": "sample world train split",
        "device": "cpu",
        "torch_threads": torch.get_num_threads(),
        "cpu": platform.processor() or platform.machine(),
        "iterations_timed": len(times),
        "seconds_per_iteration": mean,
        "iterations_per_second": 1.0 / mean,
        "note": "the machine's 2 cores were shared with other jobs while measuring; treat as a lower bound",
    }


def random_walk(episodes, env, steps: int, seed: int) -> list[dict]:
    """R2R's random baseline: uniformly random moves for ``steps`` actions, then STOP."""
    preds = []
    rng = random.Random(seed)
    for ep in episodes:
        env.reset([ep])
        for _ in range(steps):
            if env.done:
                break
            env.step([rng.randrange(len(env.candidates(0)))])
        if not env.done:
            env.step([len(env.candidates(0))])
        preds.extend(env.predictions())
    return preds


def learning(args: argparse.Namespace) -> dict:
    import torch

    from syfis.agent.config import load_config
    from syfis.agent.evaluate import default_features, evaluate_checkpoint
    from syfis.agent.train import TrainSetup, train
    from syfis.features.stores import open_features
    from syfis.navigation.env import NavEnv
    from syfis.navigation.episodes import SkipReport, load_split
    from syfis.navigation.metrics import score_trajectory, summarize

    torch.set_num_threads(args.threads or 1)
    data = sample_world(args.data_dir)
    runs = Path(args.runs)
    results: dict = {"data": str(data.root), "split": "val_unseen", "iters": args.iters,
                     "eval_episodes": args.eval_episodes, "variants": {}}

    graphs = data.graphs()
    features = open_features(default_features(data))
    val = load_split(data, "val_unseen", features, SkipReport(), graphs)
    train_eps = load_split(data, "train", features, SkipReport(), graphs)
    mean_moves = round(sum(len(ep.path) - 1 for ep in train_eps) / len(train_eps))
    env = NavEnv(graphs, features)
    preds = random_walk(val, env, mean_moves, seed=0)
    scores = [score_trajectory(graphs[ep.scan], ep.path, [s[0] for s in p["trajectory"]], ep.instr_id)
              for p, ep in zip(preds, val, strict=True)]
    results["variants"]["random walk"] = {"final": summarize(scores), "moves": mean_moves}

    variants = {"no translator": dict(use_translator=False), "blank instructions": dict(use_translator=False,
                                                                                       blank_instructions=True)}
    if args.translator:
        variants["with translator"] = dict(use_translator=True)
        # the translator's X~' / X'' in the text input, without its auxiliary losses (diagnostic)
        variants["with translator, no SIG/SS"] = dict(use_translator=True, sig_weight=0.0, ss_weight=0.0)
    for name in args.only or list(variants):
        overrides = variants[name]
        out = runs / "".join(ch if ch.isalnum() else "_" for ch in name)
        extra = {k: json.loads(v) for k, v in (kv.split("=", 1) for kv in args.set)}
        config = load_config("small", iters=args.iters, eval_every=args.eval_every,
                             eval_max_episodes=args.eval_episodes, checkpoint_every=args.iters,
                             **{**extra, **overrides})
        t0 = time.time()
        resume = (out / "latest.pt").is_file()
        summary = train(config, TrainSetup(data.root, out, translator=Path(args.translator)
                                           if overrides.get("use_translator") else None, resume=resume,
                                           pretrained=Path(args.pretrained) if args.pretrained else None),
                        progress=False)
        seconds = time.time() - t0
        final, _, _ = evaluate_checkpoint(out / "latest.pt", data.root, "val_unseen")
        curve = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
        results["variants"][name] = {
            "final": final, "train_seconds": seconds, "config": config.to_dict(), "run": str(out),
            "train_curve": [r["train"] for r in curve if "train" in r],
            "eval_curve": [r["eval"] for r in curve if "eval" in r],
        }
        print(name, {k: round(v, 3) for k, v in final.items()}, f"{seconds:.0f}s", flush=True)
        del summary
    return results


def plot_learning(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for name, v in results["variants"].items():
        if "train_curve" in v:
            it = [r["iter"] for r in v["train_curve"]]
            ax1.plot(it, [r["il"] for r in v["train_curve"]], label=name)
            ev = v["eval_curve"]
            ax2.plot([r["iter"] for r in ev], [100 * r["SR"] for r in ev], marker="o", label=name)
        else:
            ax2.axhline(100 * v["final"]["SR"], color="grey", linestyle="--", label=name)
    ax1.set(xlabel="iteration", ylabel="imitation loss", title="training")
    shown = results.get("eval_episodes", 120)
    ax2.set(xlabel="iteration", ylabel="SR (%)", title=f"{results['split']} SR (first {shown} instructions)")
    ax1.legend()
    ax2.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("mode", choices=["speed", "learning"])
    parser.add_argument("--data-dir", default=None)
    parser.add_argument("--threads", type=int, default=0)
    parser.add_argument("--iters", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=1)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--translator", default=None)
    parser.add_argument("--pretrained", default=None,
                        help="every variant starts from it: the baseline the translator was pre-trained on")
    parser.add_argument("--runs", default="runs/agent_learning")
    parser.add_argument("--eval-every", type=int, default=50)
    parser.add_argument("--eval-episodes", type=int, default=120)
    parser.add_argument("--only", nargs="*", default=None, help="variants to (re)run")
    parser.add_argument("--set", nargs="*", default=[], help="config overrides KEY=JSON for every variant")
    args = parser.parse_args()
    RESULTS.mkdir(parents=True, exist_ok=True)
    if args.mode == "speed":
        result = speed(args)
        (RESULTS / "agent.json").write_text(json.dumps(result, indent=1) + "\n")
    else:
        out = RESULTS / "agent_learning.json"
        result = learning(args)
        if out.is_file() and args.only:
            previous = json.loads(out.read_text())
            previous["variants"].update(result["variants"])
            result = previous
        out.write_text(json.dumps(result, indent=1) + "\n")
        plot_learning(result, RESULTS / "agent_learning.png")
    print(json.dumps({k: v for k, v in result.items() if k != "variants"}, indent=1))


if __name__ == "__main__":
    main()
