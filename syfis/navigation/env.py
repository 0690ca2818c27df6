"""A batched R2R navigation environment over the navigation graph and per-view visual features.

No simulator: the agent's state is (viewpoint, view index), exactly the discretized R2R action space
(docs/design.md §2). At each step the agent sees its navigable candidates — the feature of the view in which
each candidate lies (its pointId) ⊕ the angle feature of its direction relative to the agent — plus a
STOP option (an all-zero feature at index ``n_candidates``). Moving through a candidate puts the agent
at that viewpoint looking along the candidate's pointId. The teacher action is the next hop of a
shortest path to the goal (STOP at the goal); among equally short paths it keeps to the reference
path. An episode ends at STOP or after ``max_actions`` decisions (15, as in the paper's setup).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from syfis.features.stores import ANGLE_DIM, ANGLE_REPEAT, FeatureStore, feature_key
from syfis.navigation.episodes import NavEpisode
from syfis.world import geometry
from syfis.world.graph import Candidate, NavGraph

MAX_ACTIONS = 15
IGNORE = -100

# --- the environment --------------------------------------------------------------------------------


@dataclass
class StepObservation:
    """What the batch of agents sees at one step. STOP of row b is candidate ``n_candidates[b]``."""

    cand_feats: np.ndarray  # (B, K, D + 128) float32
    cand_mask: np.ndarray  # (B, K) bool, True for real candidates and STOP
    n_candidates: np.ndarray  # (B,) int
    teacher: np.ndarray  # (B,) int, IGNORE where the episode has ended
    ended: np.ndarray  # (B,) bool
    path_index: np.ndarray  # (B,) int, index on the reference path, -1 when off it


@dataclass
class _AgentState:
    episode: NavEpisode
    viewpoint: str
    view: int
    ended: bool = False
    actions: int = 0
    path_index: int = 0
    trajectory: list[list] = field(default_factory=list)


class NavEnv:
    """Batched episodes over graphs + a feature store. ``reset`` then ``observe``/``step`` until done."""

    def __init__(self, graphs: Mapping[str, NavGraph], features: FeatureStore, max_actions: int = MAX_ACTIONS,
                 cache_size: int = 20000) -> None:
        self.graphs = graphs
        self.features = features
        self.max_actions = max_actions
        self.feature_dim = features.dim + ANGLE_DIM
        self.states: list[_AgentState] = []
        self._cands: list[list[Candidate]] = []
        # (scan, viewpoint, view) -> candidate rows; bounded so real-size feature files fit in memory
        self._rows: OrderedDict[tuple[str, str, int], np.ndarray] = OrderedDict()
        self.cache_size = cache_size

    def reset(self, episodes: Sequence[NavEpisode]) -> StepObservation:
        self.states = []
        for ep in episodes:
            view = geometry.start_view_index(ep.heading)
            st = _AgentState(ep, ep.path[0], view)
            st.trajectory.append([ep.path[0], geometry.view_heading(view), geometry.view_elevation(view)])
            self.states.append(st)
        return self.observe()

    def candidates(self, b: int) -> list[Candidate]:
        st = self.states[b]
        return self.graphs[st.episode.scan].candidates(st.viewpoint)

    def candidate_features(self, scan: str, viewpoint: str, view: int) -> tuple[np.ndarray, list[Candidate]]:
        """(n + 1, D + 128): each candidate's pointId view feature ⊕ its relative angle feature; then STOP."""
        cands = self.graphs[scan].candidates(viewpoint)
        key = (scan, viewpoint, view)
        cached = self._rows.get(key)
        if cached is not None:
            self._rows.move_to_end(key)
            return cached, cands
        views = self.features[feature_key(scan, viewpoint)]
        out = np.zeros((len(cands) + 1, self.feature_dim), dtype=np.float32)
        for i, c in enumerate(cands):
            out[i, : self.features.dim] = views[c.point_id]
            out[i, self.features.dim :] = geometry.angle_feature(
                c.rel_heading(view), c.elevation, repeat=ANGLE_REPEAT
            )
        self._rows[key] = out
        if len(self._rows) > self.cache_size:
            self._rows.popitem(last=False)
        return out, cands

    def teacher_action(self, b: int) -> int:
        st = self.states[b]
        graph = self.graphs[st.episode.scan]
        goal = st.episode.path[-1]
        cands = graph.candidates(st.viewpoint)
        if st.viewpoint == goal:
            return len(cands)
        nxt = graph.shortest_path(st.viewpoint, goal)[1]
        path = st.episode.path
        if 0 <= st.path_index < len(path) - 1:
            # Ties between shortest paths go to the reference path's next hop.
            ref = path[st.path_index + 1]
            via = graph.distance(st.viewpoint, ref) + graph.distance(ref, goal)
            if via <= graph.distance(st.viewpoint, goal) + 1e-6:
                nxt = ref
        return next(i for i, c in enumerate(cands) if c.viewpoint == nxt)

    def observe(self) -> StepObservation:
        rows, self._cands = [], []
        for st in self.states:
            feats, cands = self.candidate_features(st.episode.scan, st.viewpoint, st.view)
            rows.append(feats)
            self._cands.append(cands)
        batch = len(rows)
        width = max(len(r) for r in rows)
        cand_feats = np.zeros((batch, width, self.feature_dim), dtype=np.float32)
        cand_mask = np.zeros((batch, width), dtype=bool)
        for b, r in enumerate(rows):
            cand_feats[b, : len(r)] = r
            cand_mask[b, : len(r)] = True
        ended = np.array([st.ended for st in self.states])
        teacher = np.array(
            [IGNORE if st.ended else self.teacher_action(b) for b, st in enumerate(self.states)]
        )
        return StepObservation(
            cand_feats,
            cand_mask,
            np.array([len(c) for c in self._cands]),
            teacher,
            ended,
            np.array([-1 if st.ended else st.path_index for st in self.states]),
        )

    def distance_to_goal(self, b: int) -> float:
        st = self.states[b]
        return self.graphs[st.episode.scan].distance(st.viewpoint, st.episode.path[-1])

    def step(self, actions: Sequence[int]) -> StepObservation:
        """Apply one action per row (index into that row's candidates; ``n_candidates`` = STOP).
        Ended rows ignore their action."""
        for b, (st, action) in enumerate(zip(self.states, actions, strict=True)):
            if st.ended:
                continue
            cands = self._cands[b]
            action = int(action)
            if not 0 <= action <= len(cands):
                raise ValueError(
                    f"action {action} out of range for {len(cands)} candidates ({st.episode.instr_id})"
                )
            st.actions += 1
            if action == len(cands):
                st.ended = True
                continue
            c = cands[action]
            st.viewpoint, st.view = c.viewpoint, c.point_id
            st.trajectory.append(
                [c.viewpoint, geometry.view_heading(c.point_id), geometry.view_elevation(c.point_id)]
            )
            path = st.episode.path
            if (
                st.path_index >= 0
                and st.path_index + 1 < len(path)
                and path[st.path_index + 1] == c.viewpoint
            ):
                st.path_index += 1
            else:
                st.path_index = -1  # off the reference path: no sub-instruction is being followed
            if st.actions >= self.max_actions:
                st.ended = True
        return self.observe()

    def visited(self, b: int) -> list[str]:
        """The viewpoints row ``b`` has been at, the start first (a move always changes viewpoint)."""
        return [step[0] for step in self.states[b].trajectory]

    @property
    def done(self) -> bool:
        return all(st.ended for st in self.states)

    def predictions(self) -> list[dict]:
        """The standard submission records of the current batch."""
        return [
            {"instr_id": st.episode.instr_id, "trajectory": [list(x) for x in st.trajectory]}
            for st in self.states
        ]
