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
constant prior over iterations 1-50, SR / SPL at the end; with ``--syfis``, in-agent SIG before any
fine-tuning (also with the pre-fix layout, X without [CLS]) and the share of in-agent SIG targets the
pre-training texts never contain::

    python benchmarks/bench_translator_transfer.py --work $WORK/transfer --data-dir aw --syfis syfis-aw \
        --stage1 $WORK/stage1/latest.pt --translator $WORK/translator/checkpoint.pt --iters 50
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


def sig_at_init(data_dir: str, stage1: str, translators: dict[str, Path], episodes: int = 96) -> dict:
    """In-agent SIG (nats / token) before any fine-tuning, eval mode, on the first train episodes: each
    translator as loaded, and the pre-trained one with the LSTM reading X without [CLS] (the layout
    before issue 26)."""
    from bench_translator_speed import Data, Row

    from syfis.agent.rollout import teacher_rollout

    data = Data(data_dir, 1)
    eps = data.train[:episodes]

    def measure(path: Path, old_layout: bool = False) -> float:
        torch.manual_seed(0)
        row = Row(argparse.Namespace(stage1=stage1, translator=str(path)), True, data)
        agent = row.agent.eval()
        if old_layout:
            encode = agent.encode_language

            def without_cls(ids, mask):
                state, ctx = encode(ids, mask)
                ctx.translator_text = agent.translator.read_states(ctx.tokens)
                ctx.translator_keys = agent.translator.text_keys(ctx.translator_text)
                return state, ctx

            agent.encode_language = without_cls
        total = tokens = 0.0
        with torch.no_grad():
            for i in range(0, len(eps), 16):
                r = teacher_rollout(agent, data.env, eps[i:i + 16], row.encoder, torch.device("cpu"))
                total += float(r.losses["sig"]) * r.stats["sig_tokens"]
                tokens += r.stats["sig_tokens"]
        return total / tokens

    out = {f"{kind}": measure(path) for kind, path in translators.items()}
    out["pretrained_without_cls"] = measure(translators["pretrained"], old_layout=True)
    return {"episodes": episodes, **out}


def unseen_targets(data_dir: str, syfis: str, stage1: str, episodes: int = 400) -> dict:
    """The share of in-agent SIG targets (next tokens of the current sub-instruction, [SEP] after its
    last) that never occur in the SyFiS train texts the translator was pre-trained to generate."""
    from collections import Counter

    import pyarrow.parquet as pq

    from syfis.agent.evaluate import default_features
    from syfis.data.datadir import DataDir
    from syfis.features.stores import open_features
    from syfis.navigation.episodes import SkipReport, load_split
    from syfis.runtime.checkpointing import read_weights
    from syfis.text.encoder import TextCodec
    from syfis.text.tokenizer import tokenizer_from_dict

    tok = tokenizer_from_dict(read_weights(Path(stage1), "", "stage 1")["tokenizer"])
    codec = TextCodec(tok)
    seen: Counter = Counter()
    for f in sorted((Path(syfis) / "data").glob("train-*.parquet")):
        for text in pq.read_table(f, columns=["positive"]).column("positive").to_pylist():
            seen.update(codec.encode(text) + [tok.sep_id])
    d = DataDir.open(data_dir)
    graphs = d.graphs()
    features = open_features(default_features(d))
    targets: Counter = Counter()
    for ep in load_split(d, "train", features, SkipReport(), graphs)[:episodes]:
        for i in range(len(ep.path)):
            span = ep.sub_word_mask(i)
            if span is not None:
                words = [w for w, s in zip(ep.words, span, strict=True) if s > 0]
                targets.update(([p for w in words for p in tok.pieces(w)] + [tok.sep_id])[1:])
    total = sum(targets.values())
    unseen = sum(c for t, c in targets.items() if not seen[t])
    return {"episodes": episodes, "targets": total, "never_in_pretraining_texts": unseen,
            "share": unseen / total}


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
    p.add_argument("--syfis", default=None, help="the SyFiS build the translator was pre-trained on: also "
                   "measure SIG at initialisation and the in-agent targets the pre-training never saw")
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
    if args.syfis:
        doc["sig_at_init"] = sig_at_init(args.data_dir, args.stage1, translators)
        doc["unseen_targets"] = unseen_targets(args.data_dir, args.syfis, args.stage1)
        print(json.dumps({k: doc[k] for k in ("sig_at_init", "unseen_targets")}))
    doc = json.loads(json.dumps(doc).replace(str(w.resolve().parent), "$WORK"))
    write_json(Path(args.out), doc)


if __name__ == "__main__":
    main()
