"""Rollouts of the agent in the environment: teacher forcing (IL + SIG + SS), sampling (A2C), greedy (eval).

Losses (paper §3.4): ``L = λ·L_IL + L_RL + β2·SIG + β3·SS``.
- ``L_IL``: cross-entropy of the action logits against the teacher action.
- ``L_RL``: advantage actor-critic on a sampled rollout with Recurrent VLN-BERT's rewards
  (``syfis.agent.rewards``: ±1 by distance progress + the change of nDTW per move, the miss-the-target
  penalty, 2 + 2·nDTW at a successful STOP else −2); discounted returns (γ), bootstrapped from the
  critic where the step limit cut an episode; the critic regresses the returns (½ squared error); an
  entropy bonus keeps exploration; all three averaged over live steps.
- ``L_IL``: with ``il_norm`` "batch" (the paper preset, as Recurrent VLN-BERT) summed over steps and
  divided by the batch size; "steps": mean over live steps.
- ``SIG``: the translator's generation head, at every token of the current sub-instruction, predicts the
  next token of that sub-instruction (``[SEP]`` after its last), in the agent's tokenizer (the
  translator's generation vocabulary since its pre-training read the agent's token states).
- ``SS``: per-token BCE between X_m' = σ(split head(X~')) — the scalar that makes X'' = X_m' ⊙ X — and
  the current sub-instruction's span in the full instruction.
SIG and SS are computed during the teacher-forced rollout, only for live steps on the reference path of
instructions that have an FG-R2R alignment, never after an episode has ended.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from syfis.agent.model import NavigationAgent, TextContext
from syfis.agent.rewards import discounted_returns, trajectory_rewards
from syfis.navigation.env import IGNORE, NavEnv, StepObservation
from syfis.navigation.episodes import NavEpisode
from syfis.navigation.metrics import SUCCESS_DISTANCE
from syfis.text.tokenizer import AgentTokenizer, Encoded
from syfis.world.geometry import angle_feature


@dataclass
class TextBatch:
    ids: torch.Tensor  # (B, L) long
    mask: torch.Tensor  # (B, L) bool
    word_index: np.ndarray  # (B, L-1): word of each X position (-1 for [SEP] / padding)
    last_piece: np.ndarray  # (B, L-1) bool
    x_ids: np.ndarray  # (B, L-1): the token id at each X position (padding: pad id)


class EpisodeEncoder:
    """Tokenizes episodes once (cached by the instruction's words: an instr_id is not unique across
    augmentation files or R2R-Last); ``blank`` replaces every instruction by an empty one."""

    def __init__(self, tokenizer: AgentTokenizer, max_len: int, blank: bool = False) -> None:
        self.tokenizer = tokenizer
        self.max_len = max_len
        self.blank = blank
        self._cache: dict[tuple[str, ...], Encoded] = {}

    def encode(self, ep: NavEpisode) -> Encoded:
        key = tuple(ep.words)
        enc = self._cache.get(key)
        if enc is None:
            enc = self.tokenizer.encode([] if self.blank else ep.words, self.max_len)
            self._cache[key] = enc
        return enc

    def batch(self, episodes: list[NavEpisode], device: torch.device) -> TextBatch:
        encs = [self.encode(ep) for ep in episodes]
        width = max(len(e.ids) for e in encs)
        ids = np.full((len(encs), width), self.tokenizer.pad_id, dtype=np.int64)
        mask = np.zeros((len(encs), width), dtype=bool)
        word_index = np.full((len(encs), width - 1), -1, dtype=np.int64)
        last = np.zeros((len(encs), width - 1), dtype=bool)
        for b, e in enumerate(encs):
            ids[b, : len(e.ids)] = e.ids
            mask[b, : len(e.ids)] = True
            word_index[b, : len(e.ids) - 1] = e.word_index[1:]
            last[b, : len(e.ids) - 1] = e.last_piece[1:]
        return TextBatch(
            torch.from_numpy(ids).to(device), torch.from_numpy(mask).to(device), word_index, last, ids[:, 1:]
        )

    def sub_instruction_targets(
        self, ep: NavEpisode, b: int, text: TextBatch, path_index: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(span 0/1, valid, SIG target ids) over X positions for one live step, or None without alignment.

        SIG: at every token of the current sub-instruction, the next token of that sub-instruction
        ([SEP] after its last), in the agent's tokenizer — the translator's generation vocabulary, as in
        its pre-training; unknown tokens are not targets."""
        if self.blank:
            return None
        words_in_span = ep.sub_word_mask(path_index)
        if words_in_span is None:
            return None
        wi = text.word_index[b]
        valid = wi >= 0
        span = np.where(valid, words_in_span[np.clip(wi, 0, None)], 0.0).astype(np.float32)
        if not span.any():
            return None
        sig = np.full(wi.shape, IGNORE, dtype=np.int64)
        tok = self.tokenizer
        for p in np.flatnonzero(span > 0):
            nxt = p + 1
            if nxt < len(wi) and wi[nxt] >= 0 and span[nxt] > 0:
                target = int(text.x_ids[b, nxt])
                sig[p] = IGNORE if target == tok.unk_id else target
            else:
                sig[p] = tok.sep_id
        return span, valid, sig


@dataclass
class RolloutResult:
    losses: dict[str, torch.Tensor] = field(default_factory=dict)
    stats: dict[str, float] = field(default_factory=dict)
    predictions: list[dict] = field(default_factory=list)


def _tensor(obs: StepObservation, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.from_numpy(obs.cand_feats).to(device), torch.from_numpy(obs.cand_mask).to(device)


def _start_angle(batch: int, device: torch.device) -> torch.Tensor:
    return torch.from_numpy(np.tile(angle_feature(0.0, 0.0), (batch, 1))).to(device)


def _chosen_angles(cand_feats: torch.Tensor, actions: torch.Tensor, angle_dim: int) -> torch.Tensor:
    idx = actions.clamp(min=0)[:, None, None].expand(-1, 1, cand_feats.shape[-1])
    return cand_feats.gather(1, idx)[:, 0, -angle_dim:]


def teacher_rollout(
    agent: NavigationAgent,
    env: NavEnv,
    episodes: list[NavEpisode],
    encoder: EpisodeEncoder,
    device: torch.device,
) -> RolloutResult:
    """Follow the teacher; IL cross-entropy, and SIG + SS where the translator and alignments exist."""
    c = agent.config
    text = encoder.batch(episodes, device)
    state, ctx = agent.encode_language(text.ids, text.mask)
    obs = env.reset(episodes)
    angle = _start_angle(len(episodes), device)
    il_terms, ss_terms, sig_terms = [], [], []
    il_count = ss_count = sig_count = ss_positive = 0
    while not env.done:
        feats, cmask = _tensor(obs, device)
        out = agent.step(state, ctx, angle, feats, cmask)
        teacher = torch.from_numpy(obs.teacher).to(device)
        il_terms.append(
            F.cross_entropy(
                out.logits.masked_fill(~cmask, -1e4), teacher, ignore_index=IGNORE, reduction="sum"
            )
        )
        il_count += int((teacher != IGNORE).sum())
        if agent.translator is not None:
            ss, ssn, ssp, sig, sign = _sub_instruction_losses(
                agent, out, ctx, obs, episodes, encoder, text, device
            )
            ss_terms.append(ss)
            sig_terms.append(sig)
            ss_count += ssn
            ss_positive += ssp
            sig_count += sign
        state = out.state
        angle = _chosen_angles(feats, teacher, c.angle_dim)
        obs = env.step(obs.teacher.clip(min=0))
    zero = state.sum() * 0.0
    res = RolloutResult()
    # Recurrent VLN-BERT: per-step cross-entropy summed over steps, divided by the batch ("batch");
    # "steps" averages over live steps instead (smaller by the mean episode length)
    il_norm = len(episodes) if c.il_norm == "batch" else il_count
    res.losses["il"] = torch.stack(il_terms).sum() / max(il_norm, 1)
    if agent.translator is not None:
        res.losses["ss"] = torch.stack(ss_terms).sum() / max(ss_count, 1) if ss_terms else zero
        res.losses["sig"] = torch.stack(sig_terms).sum() / max(sig_count, 1) if sig_terms else zero
    # ss_positive: live tokens inside the current span, for the constant predictor's BCE (split_stats)
    res.stats.update(il_steps=il_count, ss_tokens=ss_count, ss_positive=ss_positive, sig_tokens=sig_count)
    return res


def _sub_instruction_losses(
    agent: NavigationAgent,
    out,
    ctx: TextContext,
    obs: StepObservation,
    episodes: list[NavEpisode],
    encoder: EpisodeEncoder,
    text: TextBatch,
    device: torch.device,
) -> tuple[torch.Tensor, int, int, torch.Tensor, int]:
    """(SS BCE sum, live tokens, of which in the span, SIG CE sum, SIG targets) of one step."""
    shape = ctx.mask.shape
    span = np.zeros(shape, dtype=np.float32)
    valid = np.zeros(shape, dtype=bool)
    sig = np.full(shape, IGNORE, dtype=np.int64)
    for b, ep in enumerate(episodes):
        if obs.ended[b] or obs.path_index[b] < 0:
            continue
        targets = encoder.sub_instruction_targets(ep, b, text, int(obs.path_index[b]))
        if targets is None:
            continue
        span[b], valid[b], sig[b] = targets
    valid_t = torch.from_numpy(valid).to(device)
    # SS trains the very X_m' = sigmoid(split_logits) that scales X into X''
    bce = F.binary_cross_entropy_with_logits(
        out.split_logits, torch.from_numpy(span).to(device), reduction="none"
    )
    ss = (bce * valid_t).sum()
    positive = int((span * valid).sum())
    if agent.config.freeze_translator:  # a fixed translator has nothing for SIG to train
        return ss, int(valid.sum()), positive, out.split_logits.sum() * 0.0, 0
    # the generation head runs only at the tokens with a target (a quarter of them or fewer)
    rows, cols = np.nonzero(sig != IGNORE)
    rows_t, cols_t = torch.from_numpy(rows).to(device), torch.from_numpy(cols).to(device)
    gen_logits = agent.translator.generate_logits(out.translated[rows_t, cols_t],
                                                  out.translator_text[rows_t, cols_t])
    if len(rows):
        ce = F.cross_entropy(gen_logits, torch.from_numpy(sig[rows, cols]).to(device), reduction="sum")
    else:
        ce = gen_logits.sum() * 0.0  # keeps every parameter in the graph (DDP)
    return ss, int(valid.sum()), positive, ce, len(rows)


def sample_rollout(
    agent: NavigationAgent,
    env: NavEnv,
    episodes: list[NavEpisode],
    encoder: EpisodeEncoder,
    device: torch.device,
    generator: torch.Generator | None = None,
) -> RolloutResult:
    """Sample actions from the policy; A2C loss (policy + critic + entropy) on Recurrent VLN-BERT's
    rewards (``syfis.agent.rewards``), bootstrapped from the critic where the step limit cut an episode."""
    c = agent.config
    text = encoder.batch(episodes, device)
    state, ctx = agent.encode_language(text.ids, text.mask)
    obs = env.reset(episodes)
    batch = len(episodes)
    angle = _start_angle(batch, device)
    log_probs, entropies, values, live = [], [], [], []
    stopped = np.zeros(batch, dtype=bool)
    while not env.done:
        feats, cmask = _tensor(obs, device)
        out = agent.step(state, ctx, angle, feats, cmask)
        alive = ~obs.ended
        probs = out.logits.softmax(dim=-1)
        actions = torch.multinomial(probs.detach(), 1, generator=generator)[:, 0]
        logp = torch.log_softmax(out.logits, dim=-1)
        log_probs.append(logp.gather(1, actions[:, None])[:, 0])
        entropies.append(-(probs * logp.masked_fill(~cmask, 0.0)).sum(dim=-1))
        values.append(agent.critic(out.state))
        acts = actions.cpu().numpy()
        stopped |= alive & (acts == obs.n_candidates)
        live.append(alive)
        state = out.state
        angle = _chosen_angles(feats, actions, c.angle_dim)
        obs = env.step(acts)
    # the rewards depend on the trajectories only, so they are computed once the batch has ended
    live_steps = np.stack(live)
    rewards = np.zeros(live_steps.shape, dtype=np.float32)
    for b, ep in enumerate(episodes):
        r = trajectory_rewards(env.graphs[ep.scan], ep.path, env.visited(b), bool(stopped[b]))
        assert len(r) == live_steps[:, b].sum(), "one reward per action of the episode"
        rewards[: len(r), b] = r
    # an episode the step limit cut gets the critic's value of the state it was cut in as the rest of
    # its return (Recurrent VLN-BERT: one more step on the last observation, value detached)
    bootstrap = np.zeros(batch, dtype=np.float32)
    if not stopped.all():
        with torch.no_grad():
            feats, cmask = _tensor(obs, device)
            last = agent.step(state, ctx, angle, feats, cmask)
            bootstrap = np.where(stopped, 0.0, agent.critic(last.state).float().cpu().numpy())
    returns = discounted_returns(rewards, live_steps, c.gamma, bootstrap)
    ret = torch.from_numpy(returns).to(device)
    mask = torch.from_numpy(live_steps.astype(np.float32)).to(device)
    v = torch.stack(values)
    lp = torch.stack(log_probs)
    ent = torch.stack(entropies)
    n = mask.sum().clamp(min=1.0)  # Recurrent VLN-BERT's default normalisation: the live steps ("total")
    advantage = (ret - v).detach()
    policy = -(lp * advantage * mask).sum() / n
    critic = 0.5 * ((ret - v) ** 2 * mask).sum() / n
    entropy = (ent * mask).sum() / n
    res = RolloutResult()
    res.losses["rl"] = policy + c.critic_weight * critic - c.entropy_weight * entropy
    if agent.translator is not None:
        # keep the translator's heads in the graph for DDP (they carry no RL loss)
        res.losses["rl"] = res.losses["rl"] + sum(p.sum() for p in _head_params(agent)) * 0.0
    final_dist = np.array([env.distance_to_goal(b) for b in range(batch)])
    res.stats.update(
        rl_return=float(returns[0].mean()),
        rl_cut=float((~stopped).mean()),
        entropy=float(entropy.detach()),
        sample_success=float(np.mean(final_dist < SUCCESS_DISTANCE)),  # as SR: where it ended
    )
    res.predictions = env.predictions()
    return res


def _head_params(agent: NavigationAgent) -> list[nn.Parameter]:
    return [p for p in agent.translator.generator.parameters() if p.requires_grad]


@torch.no_grad()
def greedy_rollout(
    agent: NavigationAgent,
    env: NavEnv,
    episodes: list[NavEpisode],
    encoder: EpisodeEncoder,
    device: torch.device,
) -> list[dict]:
    """The argmax policy; returns the submission records of the batch."""
    c = agent.config
    text = encoder.batch(episodes, device)
    state, ctx = agent.encode_language(text.ids, text.mask)
    obs = env.reset(episodes)
    angle = _start_angle(len(episodes), device)
    while not env.done:
        feats, cmask = _tensor(obs, device)
        out = agent.step(state, ctx, angle, feats, cmask)
        actions = out.logits.argmax(dim=-1)
        state = out.state
        angle = _chosen_angles(feats, actions, c.angle_dim)
        obs = env.step(actions.cpu().numpy())
    return env.predictions()
