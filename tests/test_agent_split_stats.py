"""SS measured against its prior: the constant predictor, the logging window, the teacher-forced token pass
and the position × progress lookup, against hand-computed values."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from test_agent_train import TINY, world  # noqa: F401  (the module fixture)

from syfis.agent.checkpoint import load_pretrained_translator
from syfis.agent.config import AgentConfig
from syfis.agent.model import NavigationAgent
from syfis.agent.rollout import EpisodeEncoder, teacher_rollout
from syfis.agent.split_stats import SplitTokens, SplitWindow, constant_bce, lookup_bce, split_tokens
from syfis.agent.train import TrainSetup, train
from syfis.data.datadir import DataDir
from syfis.features.stores import open_features
from syfis.navigation.env import NavEnv
from syfis.navigation.episodes import SkipReport, load_split

torch.set_num_threads(1)


def test_constant_bce_is_the_binary_entropy():
    # p = 1/4: -(0.25 ln 0.25 + 0.75 ln 0.75) = 0.25 * 1.386294 + 0.75 * 0.287682 = 0.562335
    assert constant_bce(10, 40) == pytest.approx(0.562335, abs=1e-6)
    assert constant_bce(1, 2) == pytest.approx(math.log(2))
    assert constant_bce(0, 5) < 1e-4  # all negative: a constant 0 is (almost) free
    assert math.isnan(constant_bce(0, 0))


def test_window_weights_iterations_by_their_tokens_and_restarts():
    w = SplitWindow()
    w.add({"ss": 0.5, "ss_tokens": 10, "ss_positive": 5})
    w.add({"ss": 0.2, "ss_tokens": 30, "ss_positive": 5})
    w.add({"il": 1.0})  # an iteration without SS tokens (no translator, no alignment) adds nothing
    out = w.take()
    # (0.5 * 10 + 0.2 * 30) / 40 = 0.275; 10 positives of 40 tokens: H(0.25) = 0.562335
    assert out["ss"] == pytest.approx(0.275)
    assert out["ss_prior"] == pytest.approx(0.562335, abs=1e-6)
    assert w.take() == {}


def test_lookup_is_fitted_on_one_set_and_scored_on_another():
    fit = SplitTokens(np.zeros(4, np.float32), np.array([1, 1, 0, 0], np.float32),
                      np.array([0, 0, 1, 1]), np.array([0, 0, 0, 0]))
    score = SplitTokens(np.zeros(3, np.float32), np.array([1, 0, 1], np.float32),
                        np.array([0, 1, 2]), np.array([0, 0, 0]))
    # smoothing 1 towards the fit's rate 0.5: cell 0 -> (2 + 0.5) / 3 = 5/6, cell 1 -> 0.5 / 3 = 1/6,
    # unseen cell 2 -> 0.5; BCE = -(ln 5/6 + ln 5/6 + ln 0.5) / 3 = (0.182322 * 2 + 0.693147) / 3
    assert lookup_bce(fit, score) == pytest.approx((2 * 0.182322 + 0.693147) / 3, abs=1e-6)
    # by position alone the same here; by progress alone every token gets the fit's rate
    assert lookup_bce(fit, score, by=("progress",)) == pytest.approx(math.log(2), abs=1e-6)


def test_token_pass_gives_the_same_bce_as_the_ss_loss(world):  # noqa: F811
    root, data, ckpt_path = world
    dd = DataDir.open(data.root)
    features = open_features(dd.features_dir / "tiny.h5")
    episodes = load_split(dd, "train", features, SkipReport(), dd.graphs())
    translator, _, tokenizer = load_pretrained_translator(ckpt_path)
    torch.manual_seed(0)
    agent = NavigationAgent(AgentConfig(**TINY), len(tokenizer), features.dim + 128, translator).eval()
    encoder = EpisodeEncoder(tokenizer, 80)
    env = NavEnv(dd.graphs(), features, 15)
    with torch.no_grad():
        parts = teacher_rollout(agent, env, episodes, encoder, torch.device("cpu"))
    tokens = split_tokens(agent, env, episodes, encoder, batch_size=1, device=torch.device("cpu"))
    assert len(tokens.target) == parts.stats["ss_tokens"] > 0
    assert tokens.target.sum() == parts.stats["ss_positive"]
    assert tokens.head_bce() == pytest.approx(float(parts.losses["ss"]), abs=1e-5)
    assert tokens.prior_bce() == pytest.approx(
        constant_bce(parts.stats["ss_positive"], parts.stats["ss_tokens"]))
    assert set(tokens.progress.tolist()) <= set(range(4)) and tokens.position.min() >= 0


def test_train_agent_logs_ss_and_its_prior_per_window(world):  # noqa: F811
    root, data, ckpt_path = world
    out = root / "ss_window"
    train(AgentConfig(**{**TINY, "log_every": 2}),
          TrainSetup(data.root, out, translator=ckpt_path, allow_encoder_mismatch=True), progress=False)
    records = [json.loads(line)["train"] for line in (out / "log.jsonl").read_text().splitlines()
               if "train" in line]
    assert [r["iter"] for r in records] == [2, 4]
    for r in records:
        assert 0.0 < r["ss_prior"] <= math.log(2) + 1e-9
        assert r["ss"] > 0.0


def test_split_head_reads_the_state_and_trains_at_its_own_rate(world):  # noqa: F811
    from syfis.agent.train import parameter_groups

    _, _, ckpt_path = world
    translator, _, tokenizer = load_pretrained_translator(ckpt_path)
    torch.manual_seed(0)
    config = AgentConfig(**TINY, split_lr_scale=10.0)
    agent = NavigationAgent(config, len(tokenizer), 8 + 128, translator).eval()
    assert agent.split_head[0].in_features == 32 + 32  # [X~'_i; state]
    ids = torch.tensor([[tokenizer.cls_id, 5, 6, tokenizer.sep_id]])
    state, ctx = agent.encode_language(ids, torch.ones_like(ids, dtype=torch.bool))
    feats, mask = torch.randn(1, 3, 136), torch.ones(1, 3, dtype=torch.bool)
    angle = torch.zeros(1, 128)
    a = agent.step(state, ctx, angle, feats, mask).split_logits
    b = agent.step(state + 1.0, ctx, angle, feats, mask).split_logits
    assert not torch.allclose(a, b)  # another state, another split at the same views
    groups = parameter_groups(agent)
    assert groups[1]["lr"] == pytest.approx(10 * config.lr)
    assert {id(p) for p in groups[1]["params"]} == {id(p) for p in agent.split_head.parameters()}
    assert sum(len(g["params"]) for g in groups) == len(list(agent.parameters()))
    # the paper's head (X~' alone) and configs saved before the option
    assert NavigationAgent(AgentConfig(**TINY, split_reads_state=False), len(tokenizer), 136,
                           translator).split_head[0].in_features == 32
    saved = AgentConfig(**TINY).to_dict()
    del saved["split_reads_state"]
    assert AgentConfig.from_dict(saved).split_reads_state is False


def test_the_learning_rate_schedule_keeps_the_split_heads_scale(world):  # noqa: F811
    from syfis.agent.checkpoint import load_checkpoint

    root, data, ckpt_path = world
    out = root / "lr_scale"
    train(AgentConfig(**{**TINY, "iters": 2, "split_lr_scale": 10.0}),
          TrainSetup(data.root, out, translator=ckpt_path, allow_encoder_mismatch=True), progress=False)
    groups = load_checkpoint(out / "latest.pt")["optimizer"]["param_groups"]
    assert len(groups) == 2 and groups[1]["lr"] == pytest.approx(10 * groups[0]["lr"])
