"""The translator (paper §3.3): sub-instruction and candidate views through LSTMs, soft attention, heads.

Shapes: B examples, L tokens, C candidate views, H hidden, D visual + angle feature size.

- ``encode_text(tokens) -> X~``                       (B, L, H)
- ``read_states(states) -> X~``                       (B, L, H): the text LSTM over token states
- ``encode_views(cand_feats) -> V~``                  (B, C, H)
- ``attend(text_states, text_mask, cand_feats, cand_mask) -> X~'``                        (B, L, H)
- ``generate_logits(attended, text_states) -> MLP(X~')``  (B, L, vocab): the SIG head

X~' is the Speaker attention of EnvDrop, which the paper says the translator resembles and which the
authors' code uses (HLR/VLN-trans ``r2r_src_navigator/model.py``, ``SoftDotAttention``): per token i,
ctx_i = softmax(x~_i W V~^T) V~ and X~'_i = tanh(W_o [ctx_i; x~_i]). The paper's X~' = softmax(X~ W V~^T) V~
is shorthand for it; taken literally, X~' is a convex mix of view states that carries no text state, so
the split head, which reads only X~', cannot tell one token from another (docs/agent.md, "SS").
``speaker_attention: false`` keeps that literal form (configs saved before the option existed).

Two text inputs (``TranslatorShape.text_dim``):

- **states** (``text_dim`` set; what the agent needs): the LSTM reads BERT-style token states, in
  pre-training those of a frozen :class:`~syfis.text.encoder.TextEncoder` (the agent's
  language branch), inside the agent the agent's own X. The vocabulary is the encoder's tokenizer.
- **words** (``text_dim`` None): a private word embedding over the SyFiS texts' own vocabulary; for
  studying the translator alone — it cannot spell many instruction words, so the agent refuses it.

The Sub-instruction Split head (X_m' = σ(MLP(X~'))) belongs to the agent: SS is a fine-tuning loss.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from syfis.text.vocab import BOS_ID, EOS_ID, PAD_ID
from syfis.translator.config import TranslatorConfig


@dataclass(frozen=True)
class TextKeys:
    """A text's part of the attention (``Translator.text_keys``)."""

    keys: torch.Tensor  # X~ W (B, L, H)
    text_out: torch.Tensor | None  # W_o[:, H:] x~ (B, L, H); None without the Speaker attention


@dataclass(frozen=True)
class TranslatorShape:
    vocab_size: int
    feature_dim: int  # visual feature size, without the angle feature
    text_dim: int | None = None  # size of the token states the LSTM reads; None = own word embedding


class Translator(nn.Module):
    def __init__(self, config: TranslatorConfig, shape: TranslatorShape) -> None:
        super().__init__()
        self.config = config
        self.shape = shape
        h = config.hidden
        self.view_dim = shape.feature_dim + config.angle_dim
        self.text_encoder: nn.Module | None = None  # states mode: the frozen encoder of pre-training
        self.specials = (PAD_ID, BOS_ID, EOS_ID)  # (pad, bos, eos) ids of the vocabulary
        self.embedding: nn.Module | None = None
        if shape.text_dim is None:
            self.embedding = nn.Embedding(shape.vocab_size, config.embed, padding_idx=PAD_ID)
        self.text_lstm = nn.LSTM(config.embed if shape.text_dim is None else shape.text_dim, h,
                                 batch_first=True)
        self.visual_norm = nn.LayerNorm(shape.feature_dim) if config.visual_norm else nn.Identity()
        self.view_lstm = nn.LSTM(self.view_dim, h, batch_first=True)
        self.attention = nn.Linear(h, h, bias=False)  # the W of X~ W V~^T
        # the W_o of tanh(W_o [ctx; x~]); no bias, as in the Speaker's SoftDotAttention
        self.attention_out = nn.Linear(2 * h, h, bias=False) if config.speaker_attention else None
        self.dropout = nn.Dropout(config.dropout)
        gen_in = h if config.generator_input == "attended" else 2 * h
        self.generator = nn.Sequential(nn.Linear(gen_in, h), nn.ReLU(), nn.Dropout(config.dropout),
                                       nn.Linear(h, shape.vocab_size))

    @property
    def reads_states(self) -> bool:
        return self.shape.text_dim is not None

    def attach_text_encoder(self, encoder: nn.Module, pad_id: int, bos_id: int, eos_id: int) -> None:
        """States mode: texts given as token ids go through ``encoder`` (frozen) before the LSTM."""
        if not self.reads_states or encoder.hidden != self.shape.text_dim:
            raise ValueError(f"this translator reads {self.shape.text_dim}-dimensional states; the encoder "
                             f"gives {encoder.hidden}")
        self.text_encoder = encoder
        self.specials = (pad_id, bos_id, eos_id)

    # --- encoders -----------------------------------------------------------------------------------
    def encode_text(self, tokens: torch.Tensor) -> torch.Tensor:
        """Token ids (B, L), right-padded with ``PAD_ID`` -> X~ (B, L, H).

        The LSTM is unidirectional, so right padding never changes the states of valid tokens.
        """
        if self.embedding is not None:
            return self.read_states(self.embedding(tokens))
        if self.text_encoder is None:
            raise ValueError("this translator reads token states: attach its text encoder to encode ids")
        return self.read_states(self.text_encoder(tokens))

    def read_states(self, states: torch.Tensor) -> torch.Tensor:
        """The text LSTM over token vectors (B, L, text_dim or embed) -> X~ (B, L, H)."""
        out, _ = self.text_lstm(self.dropout(states))
        return out

    def encode_views(self, cand_feats: torch.Tensor) -> torch.Tensor:
        """Candidate views (B, C, feature_dim + angle_dim), right-padded -> V~ (B, C, H)."""
        if cand_feats.shape[-1] != self.view_dim:
            raise ValueError(f"candidate features have size {cand_feats.shape[-1]}, the translator "
                             f"expects {self.view_dim} ({self.shape.feature_dim} visual + "
                             f"{self.config.angle_dim} angle)")
        visual, angles = cand_feats.split([self.shape.feature_dim, self.config.angle_dim], dim=-1)
        if self.config.blind_vision:
            visual = torch.zeros_like(visual)
        cand_feats = torch.cat([self.visual_norm(visual), angles], dim=-1)
        states, _ = self.view_lstm(self.dropout(cand_feats))
        return states

    # --- attention and heads ----------------------------------------------------------------------
    def text_keys(self, text_states: torch.Tensor) -> TextKeys:
        """What the attention computes from the text alone (x~_i W, and W_o's x~ half): once per text, for
        every set of views it meets (the agent: every step of an episode)."""
        text_out = None
        if self.attention_out is not None:
            text_out = F.linear(text_states, self.attention_out.weight[:, self.config.hidden:])
        return TextKeys(self.attention(text_states), text_out)

    def attend_states(self, text_states: torch.Tensor, view_states: torch.Tensor, cand_mask: torch.Tensor,
                      keys: TextKeys | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """X~' and the attention weights (B, L, C) from already-encoded text and views (``keys``: the
        text's ``text_keys``, when already computed)."""
        keys = keys if keys is not None else self.text_keys(text_states)
        scores = torch.einsum("blh,bch->blc", keys.keys, view_states)
        scores = scores.masked_fill(~cand_mask[:, None, :], torch.finfo(scores.dtype).min)
        weights = scores.softmax(dim=-1)
        context = torch.einsum("blc,bch->blh", weights, view_states)
        if self.attention_out is None:
            return context, weights
        # W_o [ctx; x~] = W_o[:, :H] ctx + W_o[:, H:] x~, the second half from text_keys
        ctx_out = F.linear(context, self.attention_out.weight[:, : self.config.hidden])
        return torch.tanh(ctx_out + keys.text_out), weights

    def attend(self, text_states: torch.Tensor, text_mask: torch.Tensor, cand_feats: torch.Tensor,
               cand_mask: torch.Tensor, keys: TextKeys | None = None) -> torch.Tensor:
        """X~' (the Speaker attention, module docstring) for any text representation (B, L, H); padded
        tokens give zeros."""
        attended, _ = self.attend_states(text_states, self.encode_views(cand_feats), cand_mask, keys)
        return attended * text_mask[..., None].to(attended.dtype)

    def generate_logits(self, attended: torch.Tensor,
                        text_states: torch.Tensor | None = None) -> torch.Tensor:
        """The SIG head MLP(X~') (B, L, vocab); position t predicts token t + 1."""
        x = attended
        if self.config.generator_input == "attended+text":
            if text_states is None:
                raise ValueError("this translator's generator also reads the text states; pass text_states")
            x = torch.cat([attended, text_states], dim=-1)
        return self.generator(self.dropout(x))

    # --- pre-training forward ---------------------------------------------------------------------
    def forward(self, tokens: torch.Tensor, cand_feats: torch.Tensor, cand_mask: torch.Tensor,
                text_step: torch.Tensor, gen_rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Encode N texts (N, L) against the views of their steps; return X~' (N, L, H) and SIG logits.

        ``text_step[n]`` is the step (row of ``cand_feats``, (B, C, D)) of text n, so the views of a step
        are encoded once for its positive, anchor and negatives; ``gen_rows`` are the texts (positives)
        whose next-token logits are needed.
        """
        text_states = self.encode_text(tokens)
        view_states = self.encode_views(cand_feats)
        attended, _ = self.attend_states(text_states, view_states[text_step], cand_mask[text_step])
        logits = self.generate_logits(attended[gen_rows], text_states[gen_rows])
        return attended, logits

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())
