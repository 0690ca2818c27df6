"""The pre-training objective L = α1·SIG + α2·DSL on one collated batch."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from syfis.text.vocab import PAD_ID
from syfis.translator.losses import dsl_loss, masked_mean, sig_loss, triplet_distances


@dataclass
class BatchOutputs:
    logits: torch.Tensor  # (B, L, V) SIG logits of the positives
    anchor: torch.Tensor  # (B, H) pooled X~' of the anchor
    positive: torch.Tensor  # (B, H)
    negatives: torch.Tensor  # (B, K, H)


def run_batch(model, batch: dict) -> BatchOutputs:
    """Forward one batch through the translator (or its DDP wrapper)."""
    attended, logits = model(batch["tokens"], batch["cand_feats"], batch["cand_mask"], batch["text_step"],
                             batch["positive_rows"])
    pooled = masked_mean(attended, batch["token_mask"])
    return BatchOutputs(logits=logits,
                        anchor=pooled[batch["anchor_rows"].clamp(min=0)],
                        positive=pooled[batch["positive_rows"]],
                        negatives=pooled[batch["negative_rows"].clamp(min=0)])


def losses(out: BatchOutputs, batch: dict, alpha_sig: float, alpha_dsl: float,
           margin: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(total, sig, dsl)."""
    targets = batch["targets"]
    sig = sig_loss(out.logits, targets, batch.get("pad_id", PAD_ID))
    dsl = dsl_loss(out.anchor, out.positive, out.negatives, batch["negative_mask"], margin)
    return alpha_sig * sig + alpha_dsl * dsl, sig, dsl


def ranking_correct(out: BatchOutputs, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """Per step: is the positive strictly nearer the anchor than every real negative; and is it rankable."""
    d_pos, d_neg = triplet_distances(out.anchor, out.positive, out.negatives)
    mask = batch["negative_mask"]
    nearest_negative = d_neg.masked_fill(~mask, float("inf")).min(dim=1).values
    return (d_pos < nearest_negative) & mask.any(dim=1), mask.any(dim=1)
