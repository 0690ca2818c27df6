"""Agreement of a move-category rule with human FG-R2R sub-instructions (docs/design.md §3).

A sub-instruction is labelled by a direction word (left, right, up/down the stairs, stop/wait,
straight/forward); sub-instructions without one are not scored. Two labellers:

- ``first-word``: the first direction word anywhere in the sub-instruction.
- ``first-clause`` (default): the first direction word that names a move of the first clause — words
  after "and" / "then" describe a later move ("walk past the bar and turn left"), and "left" / "right"
  that locate a landmark ("the door on your left", "to the right of the sofa", "the left side") name
  no move at all; the first move of such a sub-instruction is not scored.

The label is compared with the category of the first move of its chunk and, separately, with every
move of the chunk (STOP counts as a move of a chunk that ends at the goal).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from syfis.errors import DataError, Problem, ProblemSink, SyfisError
from syfis.motion.rules import CATEGORIES, MotionRule, path_categories
from syfis.world.episodes import FgEpisode, check_episodes_against_graphs, read_fgr2r
from syfis.world.graph import GraphStore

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


LABELLERS = ("first-clause", "first-word")
DEFAULT_LABELLER = "first-clause"
CLAUSE_WORDS = frozenset({"and", "then"})
# Verbs after which "to your left" is a turn ("turn to your left"), and words that may sit between them.
TURNING_VERBS = frozenset({"turn", "take", "make", "veer", "go", "walk", "head", "bear", "curve", "swing",
                           "move", "step", "continue", "proceed", "keep", "stay", "hang", "travel"})
_MODIFIERS = frozenset({"slightly", "slight", "hard", "sharp", "sharply", "a", "little", "bit", "immediately",
                        "quickly", "then", "back", "around", "over", "off"})
# "left" / "right" followed by these names a side of something ("left of the sofa", "the left side").
_SIDE_NOUNS = frozenset({"of", "side", "hand", "wall", "corner", "most"})


def locates(words: Sequence[str], i: int) -> bool:
    """Whether ``words[i]`` ("left" / "right") locates a landmark rather than naming a turn."""
    if i + 1 < len(words) and words[i + 1] in _SIDE_NOUNS:
        return True
    if i >= 2 and words[i - 1] in ("the", "your") and words[i - 2] == "on":
        return True  # "the door on your left"
    if i >= 2 and words[i - 1] in ("the", "your") and words[i - 2] == "to":
        j = i - 3
        while j >= 0 and words[j] in _MODIFIERS:
            j -= 1
        return j < 0 or words[j] not in TURNING_VERBS  # "the door to your left", not "turn to your left"
    return False


def direction_label(tokens: Sequence[str], labeller: str = DEFAULT_LABELLER) -> str | None:
    """The category a human sub-instruction names for its first move (None if it names none).

    "up" / "down" count only when the sub-instruction mentions stairs ("walk down the hall" is not DOWN).
    """
    if labeller not in LABELLERS:
        raise SyfisError(f"unknown labeller {labeller!r}: choose one of {', '.join(LABELLERS)}")
    words = [t.lower() for t in tokens]
    on_stairs = any(w in STAIR_WORDS for w in words)
    clause = labeller == "first-clause"
    for i, w in enumerate(words):
        if clause and i > 0 and w in CLAUSE_WORDS:
            return None
        if w in _WORD_LABELS:
            if clause and w in ("left", "right") and locates(words, i):
                continue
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
    labeller: str = DEFAULT_LABELLER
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
            "labeller": self.labeller,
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
                       skipped: Sequence[Problem] = (), progress=None,
                       labeller: str = DEFAULT_LABELLER) -> Agreement:
    """Score ``rule`` against the direction words of every FG-R2R sub-instruction.

    ``progress`` is an optional callable invoked once per episode (for a progress bar).
    """
    direction_label((), labeller)  # an unknown labeller fails before any work
    index = {c: i for i, c in enumerate(CATEGORIES)}
    result = Agreement(rule, labeller, skipped=list(skipped))
    for ep in episodes:
        cats = path_categories(graphs[ep.scan], ep.path, ep.heading, rule)
        for subs, chunks in zip(ep.sub_instructions, ep.chunks, strict=True):
            for tokens, (start, end) in zip(subs, chunks, strict=True):
                result.sub_instructions += 1
                label = direction_label(tokens, labeller)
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
                        on_start=None, progress=None, labeller: str = DEFAULT_LABELLER) -> Agreement:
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
    return evaluate_agreement(usable, graphs, rule, [*skipped, *sink.problems], progress, labeller)
