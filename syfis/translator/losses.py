"""SIG and DSL losses (paper §3.3), as pure functions over tensors."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from syfis.text.vocab import PAD_ID


def sig_loss(logits: torch.Tensor, targets: torch.Tensor, ignore_index: int = PAD_ID) -> torch.Tensor:
    """Next-token cross-entropy (B, L, V) vs (B, L), averaged over non-padding targets."""
    flat = logits.reshape(-1, logits.shape[-1])
    return F.cross_entropy(flat, targets.reshape(-1), ignore_index=ignore_index)


def masked_mean(states: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of (N, L, H) over the valid tokens of each row (mask (N, L)); a row with none gives zeros."""
    m = mask.to(states.dtype)[..., None]
    return (states * m).sum(dim=1) / m.sum(dim=1).clamp(min=1.0)


def triplet_distances(anchor: torch.Tensor, positive: torch.Tensor,
                      negatives: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Euclidean D(a, p) (B,) and D(a, n_k) (B, K) for anchor/positive (B, H) and negatives (B, K, H)."""
    d_pos = (anchor - positive).pow(2).sum(-1).clamp(min=1e-12).sqrt()
    d_neg = (anchor[:, None, :] - negatives).pow(2).sum(-1).clamp(min=1e-12).sqrt()
    return d_pos, d_neg


def dsl_loss(anchor: torch.Tensor, positive: torch.Tensor, negatives: torch.Tensor,
             negative_mask: torch.Tensor, margin: float = 1.0) -> torch.Tensor:
    """Triplet loss mean over real (anchor, positive, negative_k) triples of max(D(a,p) - D(a,n) + m, 0).

    ``negative_mask`` (B, K) marks the real negatives (a step may have fewer than K, or none; a step
    without an anchor has an all-False row). With no real triple in the batch the loss is 0 (and
    still connected to the graph, so DDP sees every parameter used).
    """
    d_pos, d_neg = triplet_distances(anchor, positive, negatives)
    hinge = (d_pos[:, None] - d_neg + margin).clamp(min=0.0)
    m = negative_mask.to(hinge.dtype)
    return (hinge * m).sum() / m.sum().clamp(min=1.0)
