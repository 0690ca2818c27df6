"""Recurrent VLN-BERT (Hong et al. 2021) with the VLN-Trans translator in the loop
(Zhang & Kordjamshidi 2023).

Parameter names follow the PREVALENT-initialised Recurrent-VLN-BERT so its public weights load:
``vln_bert.embeddings.*``, ``vln_bert.lalayer.{i}.*`` (BERT layers of the language branch),
``vln_bert.addlayer.{i}.{visual_attention,visn_self_att,visn_inter,visn_output}.*`` (cross-modal layers),
``vln_bert.vision_encoder.{visn_fc,visn_layer_norm}``, ``vln_bert.pooler.dense``, and the state heads
``action_state_project.0``, ``action_LayerNorm``, ``vis_lang_LayerNorm``, ``state_proj``, ``state_LayerNorm``;
the critic is ``critic.state2value.{0,3}``.

Per episode the language branch runs once: [CLS] w1..wn [SEP] -> pooled state s0 and token states X.
Per step: the state (with the previous action's angle feature) and the candidates attend to the text
(with the translator, paper §3.4: text = [X; X~'; X'']; X~ = the translator's pre-trained text LSTM over
the agent's token states X (once per episode; in pre-training the same LSTM read the same kind of
states, see ``syfis.text.encoder``), X~' = translator.attend(X~, candidates); the Sub-
instruction Split head gives one scalar per token, X_m' = σ(MLP(X~')) ∈ (0, 1), and X'' = X_m' ⊙ X;
the SS loss trains exactly that X_m'),
then state + candidates self-attend; the state's attention scores over the candidates (mean over heads)
are the action logits, and the state is updated from the pooled state token and the attended text ⊙
attended candidates.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from syfis.agent.config import AgentConfig
from syfis.text.bert import (
    AddNorm,
    BertEmbeddings,
    BertLayer,
    Intermediate,
    MultiHeadAttention,
    SelfAttentionBlock,
    extended_mask,
)
from syfis.translator.model import TextKeys


@dataclass
class StepText:
    """The text the cross-modal layers read at one step: X, or with the translator [X; X~'; X''] where
    X'' = X_m' ⊙ X."""

    tokens: torch.Tensor  # X (B, L, H)
    translated: torch.Tensor | None = None  # X~' in the agent's space (B, L, H)
    gate: torch.Tensor | None = None  # X_m' (B, L)

    def states(self) -> torch.Tensor:
        if self.translated is None:
            return self.tokens
        return torch.cat([self.tokens, self.translated, self.gate[..., None] * self.tokens], dim=1)

    def project(self, linear: nn.Linear) -> torch.Tensor:
        """``linear(self.states())`` with one matmul over X for both X and X'': (m ⊙ x) W + b =
        m ⊙ (x W) + b, so X'' costs no projection of its own."""
        if self.translated is None:
            return linear(self.tokens)
        xw = F.linear(self.tokens, linear.weight)
        return torch.cat([xw + linear.bias, linear(self.translated), self.gate[..., None] * xw + linear.bias],
                         dim=1)


class CrossAttentionBlock(nn.Module):
    """``visual_attention`` (``att`` + ``output``): queries from one stream, keys/values from another."""

    def __init__(self, c: AgentConfig) -> None:
        super().__init__()
        self.att = MultiHeadAttention(c)
        self.output = AddNorm(c, c.hidden)

    def forward(
        self, x: torch.Tensor, text: StepText, mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        out, scores = self.att.attend(x, text.project(self.att.key), text.project(self.att.value), mask)
        return self.output(out, x), scores


class CrossModalLayer(nn.Module):
    """One LXRTX layer of Recurrent VLN-BERT: [state; candidates] attend to the text, then self-attend."""

    def __init__(self, c: AgentConfig) -> None:
        super().__init__()
        self.visual_attention = CrossAttentionBlock(c)
        self.visn_self_att = SelfAttentionBlock(c)
        self.visn_inter = Intermediate(c)
        self.visn_output = AddNorm(c, c.intermediate)

    def forward(
        self,
        state: torch.Tensor,
        text: StepText,
        text_mask: torch.Tensor,
        vis: torch.Tensor,
        sv_mask: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        sv = torch.cat([state, vis], dim=1)
        sv, cross_scores = self.visual_attention(sv, text, text_mask)
        sv, self_scores = self.visn_self_att(sv, sv_mask)
        sv = self.visn_output(self.visn_inter(sv), sv)
        # state -> text scores and state -> candidate scores, per head
        return sv[:, :1], sv[:, 1:], cross_scores[:, :, 0, :], self_scores[:, :, 0, 1:]


class VisionEncoder(nn.Module):
    def __init__(self, c: AgentConfig, feature_dim: int) -> None:
        super().__init__()
        self.visn_fc = nn.Linear(feature_dim, c.hidden)
        self.visn_layer_norm = nn.LayerNorm(c.hidden, eps=1e-12)
        self.dropout = nn.Dropout(c.dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.dropout(self.visn_layer_norm(self.visn_fc(x)))


class Pooler(nn.Module):
    def __init__(self, c: AgentConfig) -> None:
        super().__init__()
        self.dense = nn.Linear(c.hidden, c.hidden)

    def forward(self, first: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.dense(first))


class VLNBert(nn.Module):
    """The PREVALENT backbone: language branch (``lalayer``) and cross-modal branch (``addlayer``)."""

    def __init__(self, c: AgentConfig, vocab_size: int, feature_dim: int) -> None:
        super().__init__()
        self.embeddings = BertEmbeddings(c, vocab_size)
        self.lalayer = nn.ModuleList(BertLayer(c) for _ in range(c.la_layers))
        self.addlayer = nn.ModuleList(CrossModalLayer(c) for _ in range(c.vl_layers))
        self.vision_encoder = VisionEncoder(c, feature_dim)
        self.pooler = Pooler(c)


class Critic(nn.Module):
    def __init__(self, c: AgentConfig) -> None:
        super().__init__()
        width = 512 if c.hidden >= 512 else c.hidden
        self.state2value = nn.Sequential(
            nn.Linear(c.hidden, width), nn.ReLU(), nn.Dropout(c.critic_dropout), nn.Linear(width, 1)
        )

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        return self.state2value(state).squeeze(-1)


@dataclass
class TextContext:
    """What the language branch produced for a batch, reused at every step."""

    tokens: torch.Tensor  # (B, L-1, H): X, the token states without [CLS]
    mask: torch.Tensor  # (B, L-1) bool
    # (B, L-1, Ht): X~, the translator's text LSTM over X; None without translator
    translator_text: torch.Tensor | None = None
    translator_keys: TextKeys | None = None  # X~'s part of the translator's attention, once per episode


@dataclass
class StepOutput:
    state: torch.Tensor  # (B, H) the updated recurrent state
    logits: torch.Tensor  # (B, K) action scores, -inf where masked
    translated: torch.Tensor | None  # (B, L-1, Ht) X~' (translator's space), None without translator
    translator_text: torch.Tensor | None  # (B, L-1, Ht) X~, X as the translator's LSTM reads it
    split_logits: torch.Tensor | None = None  # (B, L-1): X_m' = sigmoid(split_logits)


class NavigationAgent(nn.Module):
    """Recurrent VLN-BERT + (optionally) the translator; ``critic`` estimates state values for A2C."""

    def __init__(
        self, config: AgentConfig, vocab_size: int, feature_dim: int, translator: nn.Module | None = None
    ):
        super().__init__()
        c = self.config = config
        self.vocab_size = vocab_size
        self.feature_dim = feature_dim  # visual + angle, as the environment provides
        self.vln_bert = VLNBert(c, vocab_size, feature_dim)
        self.action_state_project = nn.Sequential(nn.Linear(c.hidden + c.angle_dim, c.hidden), nn.Tanh())
        self.action_LayerNorm = nn.LayerNorm(c.hidden, eps=c.layer_norm_eps)
        self.vis_lang_LayerNorm = nn.LayerNorm(c.hidden, eps=c.layer_norm_eps)
        self.state_proj = nn.Linear(c.hidden * 2, c.hidden)
        self.state_LayerNorm = nn.LayerNorm(c.hidden, eps=c.layer_norm_eps)
        self.drop_env = nn.Dropout(c.feat_dropout)
        self.critic = Critic(c)
        self.translator = translator
        if translator is not None:
            ht = translator.config.hidden
            if translator.view_dim != feature_dim:
                raise ValueError(
                    f"the translator reads {translator.view_dim}-dimensional candidate views but the "
                    f"environment gives {feature_dim}"
                )
            if translator.shape.text_dim != c.hidden:
                raise ValueError(
                    "the translator must read the agent's token states: pre-train it with "
                    f"`syfis train-translator --text-encoder AGENT_CKPT` (it reads "
                    f"{translator.shape.text_dim or 'its own word'}-dimensional text input, the agent's "
                    f"hidden size is {c.hidden})"
                )
            translator.text_encoder = None  # the agent gives the translator its own X
            # Identity at the paper's size (translator hidden = BERT hidden = 768).
            self.translator_to_text = nn.Identity() if ht == c.hidden else nn.Linear(ht, c.hidden)
            # the Sub-instruction Split head: X_m' = sigmoid(MLP(X~')), one scalar per token (with
            # split_reads_state, MLP([X~'; state]): the departure of docs/agent.md, "SS")
            split_in = ht + (c.hidden if c.split_reads_state else 0)
            self.split_head = nn.Sequential(nn.Linear(split_in, ht), nn.ReLU(), nn.Linear(ht, 1))

    def train(self, mode: bool = True) -> NavigationAgent:
        super().train(mode)
        if self.translator is not None and self.config.freeze_translator:
            self.translator.train(False)  # a fixed translator: no dropout either
        return self

    def freeze_translator(self) -> None:
        """Keep the pre-trained translator fixed (VLN-Trans-R2R, the paper's "without further training"
        rows): its tensors get no gradient; the split head and the backbone still train."""
        if self.translator is not None:
            for p in self.translator.parameters():
                p.requires_grad_(False)
            self.translator.train(False)

    # --- language branch: once per episode --------------------------------------------------------
    def encode_language(self, ids: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, TextContext]:
        """Token ids (B, L) with [CLS] first -> initial state (B, H) and the text context."""
        x = self.vln_bert.embeddings(ids)
        ext = extended_mask(mask, x.dtype)
        for layer in self.vln_bert.lalayer:
            x = layer(x, ext)
        tokens = x[:, 1:]
        translator_text = None
        if self.translator is not None:
            # the LSTM reads [CLS] w1..wn [SEP], the layout of its pre-training (the frozen encoder's
            # states start at [CLS], which predicts the first word); X~ is kept at X's positions
            translator_text = self.translator.read_states(x)[:, 1:]
        keys = self.translator.text_keys(translator_text) if translator_text is not None else None
        return self.vln_bert.pooler(x[:, 0]), TextContext(tokens, mask[:, 1:], translator_text, keys)

    # --- one navigation step ----------------------------------------------------------------------
    def step(
        self,
        state: torch.Tensor,
        text: TextContext,
        action_angle: torch.Tensor,
        cand_feats: torch.Tensor,
        cand_mask: torch.Tensor,
    ) -> StepOutput:
        c = self.config
        state_in = self.action_LayerNorm(self.action_state_project(torch.cat([state, action_angle], dim=-1)))
        visual, angle = cand_feats.split([self.feature_dim - c.angle_dim, c.angle_dim], dim=-1)
        cand_feats = torch.cat([self.drop_env(visual), angle], dim=-1)

        step_text, tmask = StepText(text.tokens), text.mask
        translated = translator_text = split_logits = None
        if self.translator is not None:
            translator_text = text.translator_text
            translated, split_logits = self._translate(state_in, text, cand_feats, cand_mask)
            # X'' = X_m' ⊙ X, X_m' the split head's scalar per token
            gate = torch.sigmoid(split_logits)
            step_text = StepText(text.tokens, self.translator_to_text(translated), gate)
            tmask = torch.cat([tmask, tmask, tmask], dim=1)

        vis_embed = self.vln_bert.vision_encoder(cand_feats)
        text_ext = extended_mask(tmask, vis_embed.dtype)
        sv_mask = torch.cat([torch.ones_like(cand_mask[:, :1]), cand_mask], dim=1)
        sv_ext = extended_mask(sv_mask, vis_embed.dtype)
        s, vis = state_in[:, None, :], vis_embed
        for layer in self.vln_bert.addlayer:
            s, vis, text_scores, cand_scores = layer(s, step_text, text_ext, vis, sv_ext)
        h = self.vln_bert.pooler(s[:, 0])
        text_logits = text_scores.mean(dim=1)
        logits = cand_scores.mean(dim=1).masked_fill(~cand_mask, float("-inf"))
        attended_text = (text_logits.softmax(dim=-1)[..., None] * step_text.states()).sum(dim=1)
        attended_vis = (logits.softmax(dim=-1)[..., None] * vis_embed).sum(dim=1)
        mixed = self.vis_lang_LayerNorm(attended_text * attended_vis)
        new_state = self.state_LayerNorm(self.state_proj(torch.cat([h, mixed], dim=-1)))
        return StepOutput(new_state, logits, translated, translator_text, split_logits)

    def _translate(self, state_in: torch.Tensor, text: TextContext, cand_feats: torch.Tensor,
                   cand_mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """X~' (B, L-1, Ht) and the split head's logits (B, L-1) of one step."""
        # the translator sees the real candidate views only (STOP is the last valid entry of a row), as
        # in its pre-training
        views_mask = cand_mask.clone()
        views_mask[torch.arange(cand_mask.shape[0]), cand_mask.sum(dim=1) - 1] = False
        translated = self.translator.attend(text.translator_text, text.mask, cand_feats, views_mask,
                                            text.translator_keys)
        if not self.config.split_reads_state:
            return translated, self.split_head(translated).squeeze(-1)
        # MLP([X~'_i; state]) (the step's state: recurrent state + previous action, where the agent is on
        # its path); the first layer's state half W_s·state + b is the same for every token, so it is
        # computed once per row: W [x; s] + b = W_x x + (W_s s + b)
        first, act, last = self.split_head
        ht = translated.shape[-1]
        hidden = (F.linear(translated, first.weight[:, :ht])
                  + F.linear(state_in, first.weight[:, ht:], first.bias)[:, None, :])
        return translated, last(act(hidden)).squeeze(-1)

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())
