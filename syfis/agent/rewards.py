"""The A2C rewards and returns of Recurrent VLN-BERT (``r2r_src/agent.py``, ``rollout``), one pure function
per term, so that each can be checked by hand.

Notation: ``d`` = shortest-path distance to the goal in metres *before* (``d₀``) and *after* (``d₁``) an
action; ``n`` = nDTW of the visited path against the reference
(``syfis.navigation.metrics.ndtw``) before (``n₀``)
and after (``n₁``) it. Per action:

- a move:  ``sign(d₀ − d₁) + (n₁ − n₀)``, minus ``2·(1 − d₀)`` when ``d₀ ≤ 1`` and ``d₁ > d₀`` (the agent
  stood within a metre of the goal and walked away: "miss the target");
- STOP:    ``2 + 2·n`` when ``d < 3`` (success), else ``−2``.

Departures (docs/agent.md, "RL"): a move that leaves the distance unchanged scores ``0 + (n₁ − n₀)``
(theirs raises an error: on Matterport graphs it never happens, on hand-made or generated ones it can),
and nDTW is measured in metres, as syfis evaluates it (their reward's graph weighs every edge 1).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from syfis.navigation.metrics import SUCCESS_DISTANCE, ndtw
from syfis.world.graph import NavGraph

MISS_RADIUS = 1.0  # metres: within this of the goal, walking away is penalised
STOP_SUCCESS_REWARD = 2.0
STOP_FAILURE_REWARD = -2.0


def progress_reward(last_dist: float, dist: float, last_ndtw: float, new_ndtw: float) -> float:
    """``sign(d₀ − d₁) + (n₁ − n₀)``: ±1 for getting closer / farther, plus the change of path fidelity."""
    return float(np.sign(last_dist - dist)) + (new_ndtw - last_ndtw)


def miss_target_penalty(last_dist: float, dist: float) -> float:
    """``−2·(1 − d₀)`` when ``d₀ ≤ 1`` m and ``d₁ > d₀``, else 0 (added to a move's reward)."""
    if last_dist <= MISS_RADIUS and dist > last_dist:
        return -2.0 * (MISS_RADIUS - last_dist)
    return 0.0


def move_reward(last_dist: float, dist: float, last_ndtw: float, new_ndtw: float) -> float:
    """The reward of one move: :func:`progress_reward` + :func:`miss_target_penalty`."""
    return progress_reward(last_dist, dist, last_ndtw, new_ndtw) + miss_target_penalty(last_dist, dist)


def stop_reward(dist: float, path_ndtw: float) -> float:
    """``2 + 2·nDTW`` when STOP is within 3 m of the goal (``SUCCESS_DISTANCE``, strictly), else ``−2``."""
    if dist < SUCCESS_DISTANCE:
        return STOP_SUCCESS_REWARD + 2.0 * path_ndtw
    return STOP_FAILURE_REWARD


def trajectory_rewards(
    graph: NavGraph, reference: Sequence[str], visited: Sequence[str], stopped: bool
) -> list[float]:
    """The reward of every action of one episode: a move to each of ``visited[1:]``, then STOP if
    ``stopped`` (an episode cut at the step limit ends on a move)."""
    goal = reference[-1]
    last_dist = graph.distance(visited[0], goal)
    last_ndtw = ndtw(graph, reference, visited[:1])
    out = []
    for k in range(1, len(visited)):
        dist = graph.distance(visited[k], goal)
        new_ndtw = ndtw(graph, reference, visited[: k + 1])
        out.append(move_reward(last_dist, dist, last_ndtw, new_ndtw))
        last_dist, last_ndtw = dist, new_ndtw
    if stopped:
        out.append(stop_reward(last_dist, last_ndtw))
    return out


def discounted_returns(
    rewards: np.ndarray, live: np.ndarray, gamma: float, bootstrap: np.ndarray
) -> np.ndarray:
    """``R_t = r_t + γ·R_{t+1}`` over each row's live steps, with ``R`` after its last live step =
    ``bootstrap`` (the critic's value of the state an episode was cut in at the step limit; 0 for an
    episode that stopped). ``rewards`` and ``live`` are (T, B); returns (T, B), 0 where not live."""
    rewards = np.asarray(rewards, dtype=np.float64)
    live = np.asarray(live, dtype=bool)
    bootstrap = np.asarray(bootstrap, dtype=np.float64)
    out = np.zeros(rewards.shape, dtype=np.float64)
    running = bootstrap.copy()
    for t in range(rewards.shape[0] - 1, -1, -1):
        running = np.where(live[t], rewards[t] + gamma * running, bootstrap)
        out[t] = np.where(live[t], running, 0.0)
    return out.astype(np.float32)
