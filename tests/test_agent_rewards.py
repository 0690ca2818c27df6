"""Recurrent VLN-BERT's A2C rewards and returns against values worked by hand on a small graph, and the
sampled rollout's use of them (bootstrap from the critic where the step limit cuts an episode)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from test_env import tiny_world

from syfis.agent.config import AgentConfig
from syfis.agent.model import NavigationAgent
from syfis.agent.rewards import (
    discounted_returns,
    miss_target_penalty,
    move_reward,
    progress_reward,
    stop_reward,
    trajectory_rewards,
)
from syfis.agent.rollout import EpisodeEncoder, sample_rollout
from syfis.features.stores import open_features
from syfis.navigation.env import NavEnv
from syfis.navigation.episodes import load_nav_episodes
from syfis.text.tokenizer import WordTokenizer
from syfis.world.graph import NavGraph

torch.set_num_threads(1)


@pytest.fixture
def line() -> NavGraph:
    """A(y=0) - B(y=2) - C(y=5) - D(y=9) on a line and F 0.8 m past D. Goal D: d = 9, 7, 4, 0, 0.8."""
    ids = ["A", "B", "C", "D", "F"]
    positions = np.array([[0, 0, 0], [0, 2, 0], [0, 5, 0], [0, 9, 0], [0, 9.8, 0]], dtype=float)
    neighbors = {"A": ["B"], "B": ["A", "C"], "C": ["B", "D"], "D": ["C", "F"], "F": ["D"]}
    return NavGraph("line", ids, positions, neighbors)


REFERENCE = ["A", "B", "C", "D"]


def nd(dtw_metres: float) -> float:
    """nDTW of a DTW cost against the 4-viewpoint reference: exp(-DTW / (4 · 3))."""
    return math.exp(-dtw_metres / 12)


def test_progress_reward_is_the_sign_of_the_distance_change_plus_the_ndtw_change():
    assert progress_reward(7.0, 4.0, 0.2, 0.5) == pytest.approx(1.3)
    assert progress_reward(4.0, 7.0, 0.5, 0.2) == pytest.approx(-1.3)
    assert progress_reward(4.0, 4.0, 0.5, 0.25) == pytest.approx(-0.25)  # departure: sign(0) = 0


def test_miss_the_target_penalty():
    assert miss_target_penalty(0.4, 2.0) == pytest.approx(-1.2)  # -2 (1 - 0.4)
    assert miss_target_penalty(0.0, 0.8) == pytest.approx(-2.0)
    assert miss_target_penalty(1.0, 3.0) == 0.0  # at exactly 1 m the penalty is -2 (1 - 1) = 0
    assert miss_target_penalty(1.2, 3.0) == 0.0  # farther than 1 m: none
    assert miss_target_penalty(0.4, 0.1) == 0.0  # getting closer: none
    assert move_reward(0.4, 2.0, 0.9, 0.8) == pytest.approx(-1 - 0.1 - 1.2)


def test_stop_reward():
    assert stop_reward(2.5, 0.6) == pytest.approx(2 + 1.2)
    assert stop_reward(0.0, 1.0) == pytest.approx(4.0)
    assert stop_reward(3.0, 0.9) == -2.0  # success is strictly within 3 m, as SR
    assert stop_reward(7.0, 0.9) == -2.0


def test_trajectory_rewards_by_hand(line):
    # DTW against A B C D: [A] 0+2+5+9 = 16; [A B] C-B 3 + D-B 7 = 10; [A B C] D-C 4; [A B C D] 0;
    # [.. D F] and [.. D F D] 0.8 (F-D)
    got = trajectory_rewards(line, REFERENCE, ["A", "B", "C", "D", "F", "D"], stopped=True)
    want = [
        1 + nd(10) - nd(16),
        1 + nd(4) - nd(10),
        1 + nd(0) - nd(4),
        -1 + nd(0.8) - nd(0) - 2 * (1 - 0),  # walks away from the goal it stood on: the miss penalty
        1 + 0.0,  # back from F (0.8 m): closer, no penalty; DTW unchanged
        2 + 2 * nd(0.8),  # STOP at the goal
    ]
    assert got == pytest.approx(want)


def test_trajectory_rewards_failed_stop_and_cut(line):
    assert trajectory_rewards(line, REFERENCE, ["A", "B", "C"], stopped=True) == pytest.approx(
        [1 + nd(10) - nd(16), 1 + nd(4) - nd(10), -2.0]  # STOP 4 m short
    )
    # back to A: DTW A-A, B-B, C-B 3, D-A 9 = 12; a cut episode ends on its move, without a STOP reward
    assert trajectory_rewards(line, REFERENCE, ["A", "B", "A"], stopped=False) == pytest.approx(
        [1 + nd(10) - nd(16), -1 + nd(12) - nd(10)]
    )
    assert trajectory_rewards(line, REFERENCE, ["A"], stopped=True) == [-2.0]


def test_discounted_returns_with_bootstrap():
    rewards = np.array([[1, -2, 1, 1], [1, 0, -1, 1], [3, 0, 1, 0]], dtype=np.float32)
    live = np.array([[1, 1, 1, 1], [1, 0, 1, 1], [1, 0, 1, 0]], dtype=bool)
    # rows: stopped at step 2; stopped at step 0; cut at the limit (value 5); cut after 2 steps (value 2)
    bootstrap = np.array([0.0, 0.0, 5.0, 2.0])
    got = discounted_returns(rewards, live, 0.9, bootstrap)
    want = np.array(
        [
            [1 + 0.9 * (1 + 0.9 * 3), -2, 1 + 0.9 * (-1 + 0.9 * (1 + 0.9 * 5)), 1 + 0.9 * (1 + 0.9 * 2)],
            [1 + 0.9 * 3, 0, -1 + 0.9 * (1 + 0.9 * 5), 1 + 0.9 * 2],
            [3, 0, 1 + 0.9 * 5, 0],
        ]
    )
    np.testing.assert_allclose(got, want, rtol=1e-6)


class ConstantCritic(torch.nn.Module):
    def __init__(self, value: float) -> None:
        super().__init__()
        self.value = value
        self.scale = torch.nn.Parameter(torch.zeros(()))

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        return self.value + self.scale * state.sum(dim=-1)


def test_sampled_rollout_rewards_and_bootstrap(tmp_path):
    data = tiny_world(tmp_path / "data")
    features = open_features(data.features_dir / "tiny.h5")
    eps, _ = load_nav_episodes(data.r2r_file("train"), data.graphs(), features, data.fgr2r_file("train"))
    tok = WordTokenizer.build([e.instruction for e in eps])
    config = AgentConfig(hidden=32, heads=4, intermediate=64, la_layers=1, vl_layers=1, max_positions=64,
                         gamma=0.9)
    torch.manual_seed(0)
    agent = NavigationAgent(config, len(tok), 136)
    agent.critic = ConstantCritic(7.0)
    env = NavEnv(data.graphs(), features, max_actions=1)  # every episode that moves is cut after one move
    batch = (eps * 8)[:16]
    res = sample_rollout(agent, env, batch, EpisodeEncoder(tok, 80), torch.device("cpu"),
                         generator=torch.Generator().manual_seed(3))
    first = []
    cut = 0
    for ep, pred in zip(batch, res.predictions, strict=True):
        visited = [step[0] for step in pred["trajectory"]]
        moved = len(visited) == 2
        cut += moved
        r0 = trajectory_rewards(data.graphs()[ep.scan], ep.path, visited, stopped=not moved)[0]
        first.append(r0 + (0.9 * 7.0 if moved else 0.0))  # the critic's value finishes a cut return
    assert 0 < cut < len(batch)
    assert res.stats["rl_cut"] == pytest.approx(cut / len(batch))
    assert res.stats["rl_return"] == pytest.approx(float(np.mean(first)), rel=1e-5)
    res.losses["rl"].backward()
    assert agent.critic.scale.grad is not None and torch.isfinite(res.losses["rl"])
