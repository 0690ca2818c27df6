"""Trajectories → steps: one row per (trajectory, viewpoint) with its geometry and lookup keys.

A path of n viewpoints has n steps: n − 1 moves and the STOP step at its last viewpoint. At a move
the target view t is the pointId of the next viewpoint; at STOP it is the agent's own view. The
landmark sets depend only on ``set_key = viewpoint · 36 + t``, the category only on
``(edge, agent view, arrives at the goal)`` — both are computed once per distinct key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from syfis.builder.trajectories import Trajectories
from syfis.builder.world import GraphIndex
from syfis.world.geometry import NUM_VIEWS, VIEWS_PER_ROW

_VIEW_STEP = 2 * math.pi / VIEWS_PER_ROW


@dataclass
class Steps:
    """Step arrays, all of one length; ``traj`` indexes the trajectories they came from."""

    traj: np.ndarray
    step: np.ndarray
    num_steps: np.ndarray
    viewpoint: np.ndarray  # gid
    next_viewpoint: np.ndarray  # gid, −1 at STOP
    edge: np.ndarray  # −1 at STOP
    agent_view: np.ndarray
    target_view: np.ndarray
    is_stop: np.ndarray
    arrives: np.ndarray  # the move ends the path

    def __len__(self) -> int:
        return len(self.traj)

    @property
    def set_key(self) -> np.ndarray:
        return self.viewpoint * NUM_VIEWS + self.target_view

    @property
    def move_key(self) -> np.ndarray:
        """(edge, agent view, arrives) as one integer; −1 at STOP."""
        return np.where(self.is_stop, -1, (self.edge * NUM_VIEWS + self.agent_view) * 2 + self.arrives)

    def take(self, rows: np.ndarray) -> Steps:
        return Steps(*(getattr(self, f)[rows] for f in self.__dataclass_fields__))


def start_views(headings: np.ndarray) -> np.ndarray:
    """Level view nearest each heading (vectorised ``geometry.start_view_index``: halves round up)."""
    column = np.floor(np.mod(headings, 2 * math.pi) / _VIEW_STEP + 0.5).astype(np.int64) % VIEWS_PER_ROW
    return VIEWS_PER_ROW + column


def expand(trajs: Trajectories, index: GraphIndex) -> Steps:
    """All steps of resolved trajectories (paths as gids, every move an edge)."""
    lengths = trajs.lengths()
    n = int(lengths.sum())
    traj = np.repeat(np.arange(len(trajs), dtype=np.int64), lengths)
    first = np.repeat(trajs.path_offsets[:-1], lengths)
    step = np.arange(n, dtype=np.int64) - first
    num_steps = lengths[traj]
    is_stop = step == num_steps - 1
    viewpoint = trajs.path
    next_viewpoint = np.where(is_stop, -1, np.r_[trajs.path[1:], -1] if n else trajs.path)
    moves = np.flatnonzero(~is_stop)
    if trajs.edges is not None:
        edge = trajs.edges
    else:
        edge = np.full(n, -1, dtype=np.int64)
        edge[moves] = index.edge_of(viewpoint[moves], next_viewpoint[moves])
    if (edge[moves] < 0).any():
        raise ValueError("expand() needs resolved trajectories whose moves are all edges")
    # The agent looks along the start heading, then through the view of each candidate it moved through.
    agent_view = np.empty(n, dtype=np.int64)
    starts = step == 0
    agent_view[starts] = start_views(trajs.heading)[traj[starts]]
    later = np.flatnonzero(~starts)
    agent_view[later] = index.edge_view[edge[later - 1]]
    target_view = np.where(is_stop, agent_view, index.edge_view[np.maximum(edge, 0)])
    arrives = (step == num_steps - 2).astype(np.int64)
    return Steps(
        traj, step, num_steps, viewpoint, next_viewpoint, edge, agent_view, target_view, is_stop, arrives
    )


def rel_heading_deg(steps: Steps, index: GraphIndex) -> np.ndarray:
    """Heading of the move relative to the agent's view, degrees in (−180, 180]; NaN at STOP."""
    e = np.maximum(steps.edge, 0)
    rel = index.edge_heading[e] - _VIEW_STEP * (steps.agent_view % VIEWS_PER_ROW)
    rel = np.mod(rel + math.pi, 2 * math.pi) - math.pi
    rel = np.where(rel <= -math.pi, rel + 2 * math.pi, rel)
    rel = np.where(np.isclose(rel, -math.pi), math.pi, rel)
    return np.where(steps.is_stop, np.nan, np.degrees(rel))


def elevation_deg(steps: Steps, index: GraphIndex) -> np.ndarray:
    return np.where(steps.is_stop, np.nan, np.degrees(index.edge_elevation[np.maximum(steps.edge, 0)]))
