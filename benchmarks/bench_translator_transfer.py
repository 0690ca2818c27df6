"""What translator pre-training gives the agent (issue 26, item 1): the same fine-tuning with the
pre-trained translator and with a randomly initialised one of the same architecture.

From one stage-1 baseline agent, per condition (same seed, same budget, the ablation's ``full`` row
settings): ``syfis train-agent --translator T`` for ``--iters`` iterations, logged every iteration, one
evaluation at the end on the held-out set. Conditions: translator pre-trained (``pretrained``) or its
tensors re-drawn from the architecture's initialisation (``random``; the frozen text encoder, which the
agent never uses, is kept so that the checkpoint loads the same way), with SIG weight β2 = 1 (syfis's
default; ``--sig-weights 1 0`` adds β2 = 0, no in-agent SIG: the authors weight it 1e-4 / batch,
``r2r_src_navigator/agent.py``).

Reported per run: in-agent SIG (nats / token) at iteration 1 and over iterations 1-50, SS (BCE) and its
constant prior over iterations 1-50, SR / SPL at the end::

    python benchmarks/bench_translator_transfer.py --work $WORK/transfer --data-dir aw --syfis syfis-aw \
        --stage1 $WORK/stage1/latest.pt --translator $WORK/translator/checkpoint.pt --iters 100
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_agent_ablation import RESULTS, SPLIT, _run, cli, first_instructions, write_json  # noqa: E402

from syfis.agent.split_stats import constant_bce  # noqa: E402

WINDOW = 50  # the first iterations the issue asks about


def random_translator(pretrained: Path, out: Path, seed: int) -> Path:
    """The pre-trained checkpoint with every translator tensor (not its frozen text encoder) re-drawn
    from the architecture's own initialisation under ``seed``."""
    from syfis.translator.checkpoint import build_model, load_checkpoint

    ckpt = load_checkpoint(pretrained)
    torch.manual_seed(seed)
    fresh, _ = build_model(ckpt, str(pretrained), with_text_encoder=False)  # weights loaded, then re-drawn
    for module in fresh.modules():
        if module is not fresh and hasattr(module, "reset_parameters"):
            module.reset_parameters()
    state = dict(ckpt["model"])
    for key, value in fresh.state_dict().items():
        assert key in state, key
        state[key] = value.clone()
    changed = [k for k, v in fresh.state_dict().items() if not torch.equal(v, ckpt["model"][k])]
    assert changed, "no tensor was re-drawn"
    torch.save({**ckpt, "model": state, "step": 0}, out)
    return out


def summarize_run(run: Path) -> dict:
    train, evals = [], []
    for line in (run / "log.jsonl").read_text().splitlines():
        rec = json.loads(line)
        (train if "train" in rec else evals).append(rec.get("train") or rec.get("eval"))
    first = [r for r in train if r["iter"] <= WINDOW]
    sig = [r["sig"] for r in first if r.get("sig_tokens")]
    ss_tokens = sum(r["ss_tokens"] for r in first)
    ss_sum = sum(r["ss"] * r["ss_tokens"] for r in first)
    positive = sum(r["ss_positive"] for r in first)
    last_window = [r for r in train if r["iter"] > train[-1]["iter"] - WINDOW]
    lt = sum(r["ss_tokens"] for r in last_window)
    return {
        "sig_iter1": first[0].get("sig"),
        f"sig_mean_iters_1_{WINDOW}": float(np.mean(sig)),
        f"sig_mean_iters_{WINDOW // 5 * 4 + 1}_{WINDOW}": float(np.mean(sig[-WINDOW // 5:])),
        f"ss_iters_1_{WINDOW}": ss_sum / ss_tokens,
        f"ss_prior_iters_1_{WINDOW}": constant_bce(positive, ss_tokens),
        "ss_last_window": sum(r["ss"] * r["ss_tokens"] for r in last_window) / lt,
        "ss_prior_last_window": constant_bce(sum(r["ss_positive"] for r in last_window), lt),
        "sig_curve": [[r["iter"], r.get("sig")] for r in train],
        "evals": [{"iter": e["iter"], "SR": 100 * e["SR"], "SPL": 100 * e["SPL"]} for e in evals],
    }


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--work", required=True)
    p.add_argument("--data-dir", required=True)
    p.add_argument("--stage1", required=True, help="the baseline agent the translator was pre-trained on")
    p.add_argument("--translator", required=True, help="the pre-trained translator checkpoint")
    p.add_argument("--iters", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--lr", type=float, default=5e-4)
    p.add_argument("--sig-weights", type=float, nargs="+", default=[1.0])
    p.add_argument("--out", default=str(RESULTS / "translator_transfer.json"))
    args = p.parse_args()
    w = Path(args.work)
    w.mkdir(parents=True, exist_ok=True)
    val = first_instructions(args.data_dir, w / "val_unseen_first.json")
    translators = {"pretrained": Path(args.translator),
                   "random": random_translator(Path(args.translator), w / "random_translator.pt", args.seed)}
    runs = {}
    for sig_weight in args.sig_weights:
        for kind, path in translators.items():
            name = f"{kind}_sig{sig_weight:g}"
            out = w / name
            cfg = write_json(w / f"{name}.json", {
                **SPLIT, "sig_weight": sig_weight, "seed": args.seed, "log_every": 1,
                "eval_every": args.iters, "checkpoint_every": args.iters, "rl_weight": 0.0,
                "lr": args.lr, "lr_schedule": "linear"})
            if not (out / "latest.pt").exists():
                rc, wall, cpu = _run(cli("train-agent", "--data-dir", args.data_dir, "--out", str(out),
                                         "--config", str(cfg), "--iters", str(args.iters), "--pretrained",
                                         args.stage1, "--strict-pretrained", "--translator", str(path),
                                         "--val-episodes", str(val), "--threads", "1"), w / f"{name}.out")
                if rc:
                    raise SystemExit(f"{name} failed (rc {rc}): see {w / (name + '.out')}")
                write_json(w / f"{name}.cost.json", {"wall_s": round(wall, 1), "cpu_s": round(cpu, 1)})
            runs[name] = {"translator": kind, "sig_weight": sig_weight, **summarize_run(out),
                          **json.loads((w / f"{name}.cost.json").read_text())}
            r = runs[name]
            print(f"{name:18s} SIG@1 {r['sig_iter1']:.2f}  "
                  f"SIG 1-{WINDOW} {r[f'sig_mean_iters_1_{WINDOW}']:.2f}  "
                  f"SS {r[f'ss_iters_1_{WINDOW}']:.3f} (prior {r[f'ss_prior_iters_1_{WINDOW}']:.3f})  "
                  f"SR {r['evals'][-1]['SR']:.1f}", flush=True)
    doc = {"what": __doc__.split("::")[0].strip(), "args": vars(args), "runs": runs}
    doc = json.loads(json.dumps(doc).replace(str(w.resolve().parent), "$WORK"))
    write_json(Path(args.out), doc)


if __name__ == "__main__":
    main()
