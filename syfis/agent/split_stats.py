"""How well the Sub-instruction Split head splits: its BCE against what needs no model at all.

- ``constant_bce``: the BCE of the best constant predictor (the span rate p) on a set of tokens — the
  binary entropy H(p), the prior a head must beat to carry any information.
- ``SplitWindow``: ``ss`` (mean BCE over live tokens) and ``ss_prior`` over one logging window of
  ``train-agent`` (the training log's SS is one iteration's, too noisy to compare with a prior).
- ``split_tokens``: a teacher-forced pass over episodes (no gradient) giving, per live token of a step
  with an alignment, the head's logit, the target, the token position and the path progress (the
  reference-path index).
- ``lookup_bce``: a table over (token position × path progress) fitted on one set of tokens and scored on
  another — what a head that knew where the agent is, and nothing of the words or views, would reach.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from syfis.agent.model import NavigationAgent
from syfis.agent.rollout import EpisodeEncoder
from syfis.navigation.env import NavEnv
from syfis.navigation.episodes import NavEpisode

EPS = 1e-6  # probabilities are clipped to [EPS, 1 - EPS] so that an empty cell never scores infinity


def constant_bce(positive: float, total: float) -> float:
    """BCE (nats) of predicting p = positive / total for every one of ``total`` tokens: H(p)."""
    if total <= 0:
        return float("nan")
    p = min(max(positive / total, EPS), 1 - EPS)
    return -(p * math.log(p) + (1 - p) * math.log(1 - p))


@dataclass
class SplitWindow:
    """Accumulates one logging window's SS from the per-iteration logs (mean BCE, tokens, positives)."""

    bce_sum: float = 0.0
    tokens: int = 0
    positive: int = 0

    def add(self, logs: dict) -> None:
        n = int(logs.get("ss_tokens", 0))
        if n and "ss" in logs:
            self.bce_sum += float(logs["ss"]) * n
            self.tokens += n
            self.positive += int(logs.get("ss_positive", 0))

    def take(self) -> dict[str, float]:
        """{"ss", "ss_prior"} of the window (empty without SS tokens), then start a new window."""
        out = {}
        if self.tokens:
            out = {"ss": self.bce_sum / self.tokens, "ss_prior": constant_bce(self.positive, self.tokens)}
        self.bce_sum, self.tokens, self.positive = 0.0, 0, 0
        return out


@dataclass
class SplitTokens:
    logits: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))  # head logit (nan: no head)
    target: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))  # 1 inside the span
    position: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # token index in X
    progress: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # reference-path index

    def head_bce(self) -> float:
        x, y = torch.from_numpy(self.logits), torch.from_numpy(self.target)
        return float(F.binary_cross_entropy_with_logits(x, y))

    def prior_bce(self) -> float:
        return constant_bce(float(self.target.sum()), len(self.target))


@torch.no_grad()
def split_tokens(agent: NavigationAgent, env: NavEnv, episodes: list[NavEpisode], encoder: EpisodeEncoder,
                 batch_size: int, device: torch.device) -> SplitTokens:
    """Follow the teacher over ``episodes`` and collect every live SS token (as the SS loss sees them)."""
    from syfis.agent.rollout import _chosen_angles, _start_angle, _tensor

    was_training = agent.training
    agent.eval()
    parts: list[tuple[np.ndarray, ...]] = []
    for first in range(0, len(episodes), batch_size):
        batch = episodes[first:first + batch_size]
        text = encoder.batch(batch, device)
        state, ctx = agent.encode_language(text.ids, text.mask)
        obs = env.reset(batch)
        angle = _start_angle(len(batch), device)
        while not env.done:
            feats, cmask = _tensor(obs, device)
            out = agent.step(state, ctx, angle, feats, cmask)
            for b, ep in enumerate(batch):
                if obs.ended[b] or obs.path_index[b] < 0:
                    continue
                targets = encoder.sub_instruction_targets(ep, b, text, int(obs.path_index[b]))
                if targets is None:
                    continue
                span, valid, _ = targets
                pos = np.flatnonzero(valid)
                logit = (out.split_logits[b].cpu().numpy()[pos] if out.split_logits is not None
                         else np.full(len(pos), np.nan, np.float32))
                parts.append((logit.astype(np.float32), span[pos].astype(np.float32), pos,
                              np.full(len(pos), int(obs.path_index[b]))))
            state = out.state
            teacher = torch.from_numpy(obs.teacher).to(device)
            angle = _chosen_angles(feats, teacher, agent.config.angle_dim)
            obs = env.step(obs.teacher.clip(min=0))
    agent.train(was_training)
    if not parts:
        return SplitTokens()
    return SplitTokens(*(np.concatenate(col) for col in zip(*parts, strict=True)))


def lookup_bce(fit: SplitTokens, score: SplitTokens, by: tuple[str, ...] = ("position", "progress"),
               smoothing: float = 1.0) -> float:
    """BCE on ``score`` of the span rate per cell of ``by`` estimated on ``fit``; a cell's rate is shrunk
    towards ``fit``'s overall rate by ``smoothing`` pseudo-tokens (cells unseen in ``fit`` get that rate)."""
    prior = float(fit.target.mean())

    def keys(t: SplitTokens) -> list[tuple[int, ...]]:
        return list(zip(*(getattr(t, name).tolist() for name in by), strict=True))

    pos: dict[tuple[int, ...], float] = {}
    cnt: dict[tuple[int, ...], int] = {}
    for k, y in zip(keys(fit), fit.target.tolist(), strict=True):
        pos[k] = pos.get(k, 0.0) + y
        cnt[k] = cnt.get(k, 0) + 1
    p = np.array([(pos.get(k, 0.0) + smoothing * prior) / (cnt.get(k, 0) + smoothing) for k in keys(score)])
    p = np.clip(p, EPS, 1 - EPS)
    y = score.target
    return float(-(y * np.log(p) + (1 - y) * np.log(1 - p)).mean())
