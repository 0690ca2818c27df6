"""Translator metrics on a split: SIG token accuracy and perplexity, DSL ranking, grounded landmarks."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from syfis.text.vocab import PAD_ID
from syfis.translator.data import collate, make_loader
from syfis.translator.losses import triplet_distances
from syfis.translator.model import Translator
from syfis.translator.objective import ranking_correct, run_batch


def _contains(seq: list[int], sub: list[int]) -> bool:
    n = len(sub)
    return n > 0 and any(seq[i : i + n] == sub for i in range(len(seq) - n + 1))


@torch.no_grad()
def greedy_continuations(model: Translator, prefixes: list[list[int]], cand_feats: torch.Tensor,
                         cand_mask: torch.Tensor, max_new: int = 8) -> list[list[int]]:
    """Greedy decoding from ``[BOS] + prefix`` for each step, until EOS or ``max_new`` tokens."""
    pad_id, bos_id, eos_id = model.specials
    # a states-mode translator reads [CLS] ... [SEP] texts as in its training: close each prefix
    close = [eos_id] if model.reads_states else []
    view_states = model.encode_views(cand_feats)
    seqs = [[bos_id] + p for p in prefixes]
    generated: list[list[int]] = [[] for _ in prefixes]
    done = [False] * len(prefixes)
    for _ in range(max_new):
        length = max(len(s) for s in seqs) + len(close)
        tokens = torch.full((len(seqs), length), pad_id, dtype=torch.long)
        for i, s in enumerate(seqs):
            tokens[i, : len(s) + len(close)] = torch.tensor(s + close)
        text_states = model.encode_text(tokens)
        attended, _ = model.attend_states(text_states, view_states, cand_mask)
        last = torch.tensor([len(s) - 1 for s in seqs])
        rows = torch.arange(len(seqs))
        logits = model.generate_logits(attended[rows, last][:, None], text_states[rows, last][:, None])
        logits[..., pad_id] = float("-inf")
        logits[..., bos_id] = float("-inf")
        next_ids = logits[:, 0].argmax(-1).tolist()
        for i, t in enumerate(next_ids):
            if done[i]:
                continue
            if t == eos_id:
                done[i] = True
            else:
                generated[i].append(t)
                seqs[i].append(t)
        if all(done):
            break
    return generated


@torch.no_grad()
def evaluate(model: Translator, batches, max_new: int = 8) -> dict:
    """Metrics over an iterable of collated batches (model put in eval mode, then restored)."""
    was_training = model.training
    model.eval()
    nll = 0.0
    tokens = correct_tokens = 0
    ranked = rank_correct = 0
    grounded = grounded_correct = 0  # steps with a distinctive landmark (fallback rows have none)
    grounded_all = grounded_all_correct = 0
    examples = 0
    neg_counts: list[int] = []
    pairs: dict[str, list[int]] = {}  # negative kind -> [triples ordered right, triples]
    landmarks: set[tuple[int, ...]] = set()
    device = next(model.parameters()).device  # batches come from the loader on the CPU
    for batch in batches:
        batch = {k: v.to(device) if torch.is_tensor(v) else v for k, v in batch.items()}
        out = run_batch(model, batch)
        targets = batch["targets"]
        pad = batch.get("pad_id", PAD_ID)
        valid = targets != pad
        nll += F.cross_entropy(out.logits.reshape(-1, out.logits.shape[-1]), targets.reshape(-1),
                               ignore_index=pad, reduction="sum").item()
        tokens += int(valid.sum())
        correct_tokens += int(((out.logits.argmax(-1) == targets) & valid).sum())
        ok, rankable = ranking_correct(out, batch)
        ranked += int(rankable.sum())
        rank_correct += int(ok.sum())
        neg_counts.extend(batch["negative_mask"].sum(1).tolist())
        d_pos, d_neg = triplet_distances(out.anchor, out.positive, out.negatives)
        right = (d_pos[:, None] < d_neg).tolist()
        for i, kinds in enumerate(batch["negative_kinds"]):
            for k, kind in enumerate(kinds):
                if batch["negative_mask"][i, k]:
                    tally = pairs.setdefault(kind or "unknown", [0, 0])
                    tally[0] += int(right[i][k])
                    tally[1] += 1
        examples += len(batch["verbs"])
        keep = [i for i, lm in enumerate(batch["landmarks"]) if lm]
        if keep:
            conts = greedy_continuations(model, [batch["verbs"][i] for i in keep], batch["cand_feats"][keep],
                                         batch["cand_mask"][keep], max_new=max_new)
            for i, cont in zip(keep, conts, strict=True):
                hit = int(_contains(cont, batch["landmarks"][i]))
                grounded_all += 1
                grounded_all_correct += hit
                if not batch["fallback"][i]:
                    grounded += 1
                    grounded_correct += hit
                    landmarks.add(tuple(batch["landmarks"][i]))
    model.train(was_training)
    mean_nll = nll / max(tokens, 1)
    rankable_negs = [n for n in neg_counts if n > 0]
    return {
        "examples": examples,
        "sig_loss": mean_nll,
        "sig_token_accuracy": correct_tokens / max(tokens, 1),
        "sig_perplexity": math.exp(min(mean_nll, 50.0)),
        "dsl_ranking_accuracy": rank_correct / max(ranked, 1),
        "dsl_ranked_steps": ranked,
        "dsl_chance": sum(1.0 / (n + 1) for n in rankable_negs) / max(len(rankable_negs), 1),
        **{f"dsl_triple_accuracy_{kind}": ok / n for kind, (ok, n) in sorted(pairs.items())},
        "landmark_accuracy": grounded_correct / max(grounded, 1),
        "landmark_steps": grounded,
        "landmark_distinct": len(landmarks),
        "landmark_accuracy_all": grounded_all_correct / max(grounded_all, 1),
        "landmark_steps_all": grounded_all,
    }


def eval_batches(dataset, batch_size: int, max_examples: int = 0) -> list[list[int]]:
    """Fixed batches over a validation set, evenly thinned to ``max_examples`` (0 = all)."""
    import numpy as np

    n = len(dataset)
    idx = np.arange(n)
    if 0 < max_examples < n:
        idx = np.linspace(0, n - 1, max_examples).round().astype(int)
    return [idx[i : i + batch_size].tolist() for i in range(0, len(idx), batch_size)]


def evaluate_dataset(model: Translator, dataset, batch_size: int, max_examples: int = 0,
                     num_workers: int = 0, collate_fn=None) -> dict:
    """:func:`evaluate` over a :class:`~syfis.translator.data.TranslatorDataset` in fixed batches."""
    batches = eval_batches(dataset, batch_size, max_examples)
    return evaluate(model, make_loader(dataset, batches, num_workers, 0, collate_fn or collate))
