"""BERT's embeddings and layers, named as PREVALENT / Recurrent-VLN-BERT name them so their weights load.

The agent's language branch (``vln_bert.embeddings``, ``vln_bert.lalayer.{i}``) and the frozen text
encoder the translator is pre-trained on are both built from these; the agent's cross-modal layers reuse
the attention blocks.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from syfis.text.config import TextConfig

MASKED = -10000.0  # additive attention mask, as in BERT


def extended_mask(mask: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """(B, N) bool -> (B, 1, 1, N) additive mask."""
    return (1.0 - mask[:, None, None, :].to(dtype)) * MASKED


class BertEmbeddings(nn.Module):
    def __init__(self, c: TextConfig, vocab_size: int) -> None:
        super().__init__()
        self.word_embeddings = nn.Embedding(vocab_size, c.hidden, padding_idx=0)
        self.position_embeddings = nn.Embedding(c.max_positions, c.hidden)
        self.token_type_embeddings = nn.Embedding(c.type_vocab, c.hidden)
        self.LayerNorm = nn.LayerNorm(c.hidden, eps=c.layer_norm_eps)
        self.dropout = nn.Dropout(c.dropout)

    def forward(self, ids: torch.Tensor) -> torch.Tensor:
        positions = torch.arange(ids.shape[1], device=ids.device)[None, :]
        x = (
            self.word_embeddings(ids)
            + self.position_embeddings(positions)
            + self.token_type_embeddings(torch.zeros_like(ids))
        )
        return self.dropout(self.LayerNorm(x))


class MultiHeadAttention(nn.Module):
    """Scaled dot-product attention returning the context and the raw (masked) scores (B, heads, Q, K)."""

    def __init__(self, c: TextConfig, ctx_dim: int | None = None) -> None:
        super().__init__()
        self.heads = c.heads
        self.head_dim = c.hidden // c.heads
        self.query = nn.Linear(c.hidden, c.hidden)
        self.key = nn.Linear(ctx_dim or c.hidden, c.hidden)
        self.value = nn.Linear(ctx_dim or c.hidden, c.hidden)
        self.dropout = nn.Dropout(c.dropout)

    def _split(self, x: torch.Tensor) -> torch.Tensor:
        b, n, _ = x.shape
        return x.view(b, n, self.heads, self.head_dim).transpose(1, 2)

    def forward(
        self, x: torch.Tensor, ctx: torch.Tensor, mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        return self.attend(x, self.key(ctx), self.value(ctx), mask)

    def attend(
        self, x: torch.Tensor, keys: torch.Tensor, values: torch.Tensor, mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``forward`` with the context already projected: keys / values (B, K, hidden), for callers that
        build them from parts (the agent's [X; X~'; X''], where X'' = X_m' ⊙ X reuses X's projection)."""
        q, k, v = self._split(self.query(x)), self._split(keys), self._split(values)
        scores = q @ k.transpose(-1, -2) / math.sqrt(self.head_dim) + mask
        probs = self.dropout(scores.softmax(dim=-1))
        out = (probs @ v).transpose(1, 2).reshape(x.shape[0], x.shape[1], -1)
        return out, scores


class AddNorm(nn.Module):
    """dense -> dropout -> LayerNorm(x + residual): BERT's SelfOutput / Output."""

    def __init__(self, c: TextConfig, in_dim: int) -> None:
        super().__init__()
        self.dense = nn.Linear(in_dim, c.hidden)
        self.LayerNorm = nn.LayerNorm(c.hidden, eps=c.layer_norm_eps)
        self.dropout = nn.Dropout(c.dropout)

    def forward(self, x: torch.Tensor, residual: torch.Tensor) -> torch.Tensor:
        return self.LayerNorm(self.dropout(self.dense(x)) + residual)


class Intermediate(nn.Module):
    def __init__(self, c: TextConfig) -> None:
        super().__init__()
        self.dense = nn.Linear(c.hidden, c.intermediate)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return nn.functional.gelu(self.dense(x))


class SelfAttentionBlock(nn.Module):
    """BERT's ``attention`` (``self`` + ``output``)."""

    def __init__(self, c: TextConfig) -> None:
        super().__init__()
        self.self = MultiHeadAttention(c)
        self.output = AddNorm(c, c.hidden)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        ctx, scores = self.self(x, x, mask)
        return self.output(ctx, x), scores


class BertLayer(nn.Module):
    def __init__(self, c: TextConfig) -> None:
        super().__init__()
        self.attention = SelfAttentionBlock(c)
        self.intermediate = Intermediate(c)
        self.output = AddNorm(c, c.intermediate)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        x, _ = self.attention(x, mask)
        return self.output(self.intermediate(x), x)
