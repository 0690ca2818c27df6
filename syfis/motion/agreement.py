"""Agreement of a move-category rule with human FG-R2R sub-instructions (docs/design.md §3).

A sub-instruction is labelled by the first direction word it contains (left, right, up/down the
stairs, stop/wait, straight/forward); sub-instructions without one are not scored. Its label is
compared with the category of the first move of its chunk and, separately, with every move of the
chunk (STOP counts as a move of a chunk that ends at the goal).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from syfis.episodes import FgEpisode, check_episodes_against_graphs, read_fgr2r
from syfis.errors import DataError, Problem, ProblemSink
from syfis.graph import GraphStore
from syfis.motion.rules import CATEGORIES, MotionRule, path_categories

STAIR_WORDS = frozenset({"stair", "stairs", "staircase", "stairway", "stairwell", "step", "steps"})
_WORD_LABELS = {
    "left": "LEFT",
    "right": "RIGHT",
    "upstairs": "UP",
    "downstairs": "DOWN",
    "stop": "STOP",
    "wait": "STOP",
    "straight": "FORWARD",
    "forward": "FORWARD",
}


def direction_label(tokens: Sequence[str]) -> str | None:
    """The category a human sub-instruction names, from its first direction word (None if it has none).

    "up" / "down" count only when the sub-instruction mentions stairs ("walk down the hall" is not DOWN).
    """
    words = [t.lower() for t in tokens]
    on_stairs = any(w in STAIR_WORDS for w in words)
    for w in words:
        if w in _WORD_LABELS:
            return _WORD_LABELS[w]
        if on_stairs and w in ("up", "down"):
            return "UP" if w == "up" else "DOWN"
    return None


def chunk_moves(categories: Sequence[str], start: int, end: int) -> list[str]:
    """Categories of the moves a chunk covers: leaving viewpoints start…end−1, plus STOP at the goal."""
    last = len(categories) - 1
    moves = list(categories[start:max(start + 1, end)])
    if end == last and "STOP" not in moves:
        moves.append("STOP")
    return moves


@dataclass
class Agreement:
    """Confusions (rows: human label, columns: rule category, in :data:`CATEGORIES` order)."""

    rule: MotionRule
    first: np.ndarray = field(default_factory=lambda: np.zeros((6, 6), dtype=np.int64))
    any_move: np.ndarray = field(default_factory=lambda: np.zeros((6, 6), dtype=np.int64))
    sub_instructions: int = 0
    unlabelled: int = 0
    skipped: list[Problem] = field(default_factory=list)

    @staticmethod
    def _summary(conf: np.ndarray) -> dict:
        support = conf.sum(axis=1)
        recall = {c: (float(conf[i, i] / support[i]) if support[i] else None)
                  for i, c in enumerate(CATEGORIES)}
        scored = [r for r in recall.values() if r is not None]
        total = int(conf.sum())
        return {
            "accuracy": float(np.trace(conf) / total) if total else 0.0,
            "macro_recall": float(np.mean(scored)) if scored else 0.0,
            "recall": recall,
            "support": {c: int(support[i]) for i, c in enumerate(CATEGORIES)},
            "confusion": conf.tolist(),
        }

    def to_dict(self) -> dict:
        return {
            "rule": self.rule.name,
            "theta_h_deg": self.rule.theta_h_deg,
            "theta_e_deg": self.rule.theta_e_deg,
            "categories": list(CATEGORIES),
            "sub_instructions": self.sub_instructions,
            "scored": int(self.first.sum()),
            "unlabelled": self.unlabelled,
            "skipped_instructions": len(self.skipped),
            "first_move": self._summary(self.first),
            "any_move": self._summary(self.any_move),
        }


def evaluate_agreement(episodes: Iterable[FgEpisode], graphs: GraphStore, rule: MotionRule = MotionRule(),
                       skipped: Sequence[Problem] = (), progress=None) -> Agreement:
    """Score ``rule`` against the direction words of every FG-R2R sub-instruction.

    ``progress`` is an optional callable invoked once per episode (for a progress bar).
    """
    index = {c: i for i, c in enumerate(CATEGORIES)}
    result = Agreement(rule, skipped=list(skipped))
    for ep in episodes:
        cats = path_categories(graphs[ep.scan], ep.path, ep.heading, rule)
        for subs, chunks in zip(ep.sub_instructions, ep.chunks, strict=True):
            for tokens, (start, end) in zip(subs, chunks, strict=True):
                result.sub_instructions += 1
                label = direction_label(tokens)
                if label is None:
                    result.unlabelled += 1
                    continue
                moves = chunk_moves(cats, start, end)
                result.first[index[label], index[moves[0]]] += 1
                hit = label if label in moves else moves[0]
                result.any_move[index[label], index[hit]] += 1
        if progress is not None:
            progress()
    return result


def evaluate_fgr2r_file(path: str | Path, graphs: GraphStore, rule: MotionRule = MotionRule(),
                        on_start=None, progress=None) -> Agreement:
    """Read an FG-R2R file, drop (and report) episodes its graphs cannot replay, and score ``rule``."""
    episodes, skipped = read_fgr2r(path)
    sink = ProblemSink(strict=False)
    usable = []
    for ep in episodes:
        before = len(sink)
        check_episodes_against_graphs([ep], graphs, path, sink)
        if len(sink) == before:
            usable.append(ep)
    if not any(chunks for ep in usable for chunks in ep.chunks):
        problems = [*skipped, *sink.problems]
        first = f"; first: {problems[0]}" if problems else ""
        raise DataError(path, "", "no FG-R2R sub-instructions to score",
                        f"{len(problems)} records or instructions were skipped{first}")
    if on_start is not None:
        on_start(len(usable))
    return evaluate_agreement(usable, graphs, rule, [*skipped, *sink.problems], progress)
