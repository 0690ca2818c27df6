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
from pathlib import Path

import numpy as np

from syfis import geometry
from syfis.counts import Counts
from syfis.episodes import FgEpisode, check_episodes_against_graphs, read_episodes, read_fgr2r
from syfis.errors import ProblemSink
from syfis.features import ANGLE_DIM, ANGLE_REPEAT, FeatureStore, feature_key
from syfis.graph import Candidate, NavGraph
from syfis.text.vocab import instruction_words

MAX_ACTIONS = 15
IGNORE = -100

# --- sub-instruction alignment (FG-R2R) -------------------------------------------------------------


def _same_word(lemma: str, word: str) -> bool:
    # FG-R2R tokens are lemmatised ("walked" -> "walk"): equal, or sharing a 3-letter stem.
    return lemma == word or (len(lemma) >= 3 and len(word) >= 3 and lemma[:3] == word[:3])


def align_sub_instructions(words: Sequence[str], subs: Sequence[Sequence[str]]) -> list[int]:
    """Sub-instruction index of every instruction word (-1 where nothing could be aligned).

    A monotone alignment maximising the number of matched words (LCS); unmatched words take the label
    of the previous matched word (the first ones the next), so each sub-instruction is one contiguous span.
    """
    lemmas = [(lemma, k) for k, sub in enumerate(subs) for lemma in sub]
    n, m = len(lemmas), len(words)
    if n == 0 or m == 0:
        return [-1] * m
    score = np.zeros((n + 1, m + 1), dtype=np.int32)
    for i in range(1, n + 1):
        lemma = lemmas[i - 1][0]
        for j in range(1, m + 1):
            best = max(score[i - 1, j], score[i, j - 1])
            if _same_word(lemma, words[j - 1]):
                best = max(best, score[i - 1, j - 1] + 1)
            score[i, j] = best
    labels = [-1] * m
    i, j = n, m
    while i > 0 and j > 0:
        if _same_word(lemmas[i - 1][0], words[j - 1]) and score[i, j] == score[i - 1, j - 1] + 1:
            labels[j - 1] = lemmas[i - 1][1]
            i, j = i - 1, j - 1
        elif score[i - 1, j] >= score[i, j - 1]:
            i -= 1
        else:
            j -= 1
    matched = [x for x in labels if x >= 0]
    if not matched:
        return labels
    current = matched[0]
    for j in range(m):
        if labels[j] >= 0:
            current = labels[j]
        labels[j] = current
    return labels


def sub_instruction_at(chunks: Sequence[tuple[int, int]], path_index: int) -> int:
    """The sub-instruction being followed at reference-path index ``path_index``.

    Chunks share boundary viewpoints; at a boundary the agent is about to follow the next chunk
    (start ≤ i < end), and at a chunk's last viewpoint with no later chunk it is that chunk.
    """
    for k, (start, end) in enumerate(chunks):
        if start <= path_index < end:
            return k
    for k in range(len(chunks) - 1, -1, -1):
        start, end = chunks[k]
        if start <= path_index <= end:
            return k
    return -1


# --- episodes -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NavEpisode:
    """One instruction to follow. ``chunks``/``word_labels`` are empty without FG-R2R alignment."""

    instr_id: str
    scan: str
    path: list[str]
    heading: float
    instruction: str
    words: list[str]
    chunks: list[tuple[int, int]] = field(default_factory=list)
    word_labels: list[int] = field(default_factory=list)

    @property
    def has_alignment(self) -> bool:
        return bool(self.chunks) and any(x >= 0 for x in self.word_labels)

    def sub_word_mask(self, path_index: int) -> np.ndarray | None:
        """0/1 over ``words``: the current sub-instruction's span, or None where there is no alignment."""
        if not self.has_alignment or path_index < 0:
            return None
        k = sub_instruction_at(self.chunks, path_index)
        if k < 0:
            return None
        mask = np.array([x == k for x in self.word_labels], dtype=np.float32)
        return mask if mask.any() else None


class SkipReport(Counts):
    """Counted reasons for leaving episodes out, with the first few examples of each."""

    def lines(self) -> list[str]:
        most_first = sorted(self.counts.items(), key=lambda item: -item[1])  # ties: first met first
        return [f"{n} skipped: {reason} (e.g. {'; '.join(self.examples.get(reason, []))})"
                for reason, n in most_first]


def _missing_feature_viewpoints(graph: NavGraph, features: FeatureStore) -> set[str]:
    return {vp for vp in graph.viewpoints if feature_key(graph.scan, vp) not in features}


def load_nav_episodes(
    file: str | Path,
    graphs: Mapping[str, NavGraph],
    features: FeatureStore,
    fg_file: str | Path | None = None,
    skips: SkipReport | None = None,
) -> tuple[list[NavEpisode], SkipReport]:
    """Instructions of an R2R-schema file (R2R, R4R, R2R-Last, augmentation) that can be navigated.

    Left out, counted by reason: records that do not parse, paths that disagree with the graphs,
    and episodes from whose start a viewpoint without features is reachable (the agent could walk there).
    With ``fg_file`` (FG-R2R), instructions get their sub-instruction chunks and word alignment.
    """
    file = Path(file)
    skips = skips or SkipReport()
    sink = ProblemSink(strict=False)
    episodes = read_episodes(file, sink, require_path=True)
    check_episodes_against_graphs(episodes, graphs, file, sink)
    bad_paths = set()
    for problem in sink.errors:
        # graph problems name records "path_id X[ step k]"; unparsable records never became episodes
        if problem.record.startswith("path_id "):
            bad_paths.add(problem.record.split(" step")[0])
        skips.add(f"episode does not match the data: {problem.reason}"[:120], f"{file.name} {problem.record}")
    fg: dict[str, FgEpisode] = {}
    if fg_file is not None and Path(fg_file).is_file():
        fg_episodes, _problems = read_fgr2r(fg_file)
        fg = {ep.path_id: ep for ep in fg_episodes}
    missing_cache: dict[str, set[str]] = {}
    out: list[NavEpisode] = []
    for ep in episodes:
        if f"path_id {ep.path_id}" in bad_paths:
            continue
        graph = graphs[ep.scan]
        if ep.scan not in missing_cache:
            missing_cache[ep.scan] = _missing_feature_viewpoints(graph, features)
        missing = missing_cache[ep.scan]
        if missing:
            reach = graph.distances_from(ep.path[0])
            reachable_missing = [vp for vp in missing if np.isfinite(reach[graph.index[vp]])]
            if reachable_missing:
                for j in range(len(ep.instructions)):
                    skips.add(
                        f"a viewpoint reachable from the start has no features in {features.path.name}",
                        f"{file.name} {ep.instr_id(j)}: {ep.scan}_{sorted(reachable_missing)[0]}",
                    )
                continue
        fg_ep = fg.get(ep.path_id)
        for j, text in enumerate(ep.instructions):
            words = instruction_words(text)
            chunks: list[tuple[int, int]] = []
            labels: list[int] = []
            if fg_ep is not None and fg_ep.path == ep.path and j < len(fg_ep.chunks) and fg_ep.chunks[j]:
                chunks = list(fg_ep.chunks[j])
                labels = align_sub_instructions(words, fg_ep.sub_instructions[j])
            out.append(
                NavEpisode(ep.instr_id(j), ep.scan, list(ep.path), ep.heading, text, words, chunks, labels)
            )
    return out, skips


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
