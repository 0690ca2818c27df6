"""Assembly of a step's triplet (docs/design.md §6), vectorised over all steps of a chunk.

Per step: the positive's phrase is drawn from the step's category without repeating inside the
trajectory while unused phrases remain; the anchor uses the same landmark with a phrase whose
*head verb* differs from the positive's; each of the N negatives pairs a phrase of the same category
(distinct from the positive's and the anchor's while enough exist) with a negative landmark.
``hard_negatives`` of the N come from the hard pool (T ∩ O) when it is big enough, the rest from the
easy pool (O ∖ T); a short pool is topped up from the other; when both together hold fewer than N,
the step keeps what exists and ``num_negatives`` says how many.

Draw numbers inside a step's stream are fixed per purpose, so changing N or the mix never moves
the positive's or the anchor's draw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from syfis.builder import draws
from syfis.builder.verbs import PhraseIndex

DRAW_POSITIVE = 0
DRAW_ANCHOR = 1
DRAW_NEGATIVE_VERBS = 2
DRAW_HARD = 100
DRAW_EASY = 200
MAX_NEGATIVES = 98


@dataclass(frozen=True)
class VerbDraws:
    """Global phrase indices (−1 = none) of the positive, the anchor and each negative."""

    positive: np.ndarray
    anchor: np.ndarray
    negatives: np.ndarray  # (rows, N)


@dataclass(frozen=True)
class NegativeDraws:
    """Negative landmark ids, left-aligned: the hard ones first, then the easy ones; −1 padded."""

    labels: np.ndarray  # (rows, N)
    hard: np.ndarray  # (rows, N) bool
    count: np.ndarray  # (rows,)


def _compact_first(values: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """Keep, per row, the first ``limit`` non-negative values (in column order); −1 elsewhere."""
    valid = values >= 0
    rank = np.cumsum(valid, axis=1)
    keep = valid & (rank <= limit[:, None])
    return np.where(keep, values, -1)


def draw_verbs(
    index: PhraseIndex,
    category: np.ndarray,
    traj: np.ndarray,
    step: np.ndarray,
    streams: np.ndarray,
    num_negatives: int,
) -> VerbDraws:
    """Phrases of positive, anchor and negatives for every step (indices into ``index.phrases``)."""
    if not 0 <= num_negatives <= MAX_NEGATIVES:
        raise ValueError(f"the number of negatives must be in 0..{MAX_NEGATIVES}, got {num_negatives}")
    rows = len(category)
    start = index.start[category]
    n = index.count[category]
    group = traj.astype(np.int64) * len(index.categories) + category
    pos_local = draws.draw_without_repeats(group, step, n, streams, DRAW_POSITIVE)
    has_phrase = pos_local >= 0
    positive = np.where(has_phrase, start + pos_local, -1)

    safe_pos = np.maximum(positive, 0)
    n_other = np.where(has_phrase, index.other_verb_count[safe_pos], 0)
    u = draws.randint(streams, DRAW_ANCHOR, n_other)
    anchor_local = np.where(
        n_other > 0, index.other_verb[safe_pos, np.minimum(u, index.other_verb.shape[1] - 1)], -1
    )
    anchor = np.where(anchor_local >= 0, start + anchor_local, -1)

    neg_local = np.full((rows, num_negatives), -1, dtype=np.int64)
    for i in range(num_negatives):
        taken = np.concatenate([pos_local[:, None], anchor_local[:, None], neg_local[:, :i]], axis=1)
        # Avoid all earlier phrases while the category has enough; the positive's is avoided longest.
        avoid = _compact_first(taken, np.maximum(n - 1, 0))
        avail = n - (avoid >= 0).sum(axis=1)
        pick = draws.nth_unused(draws.randint(streams, DRAW_NEGATIVE_VERBS + i, avail), avoid)
        neg_local[:, i] = np.where(has_phrase, pick, -1)
    negatives = np.where(neg_local >= 0, start[:, None] + neg_local, -1)
    return VerbDraws(positive, anchor, negatives)


def negative_counts(
    hard_size: np.ndarray, easy_size: np.ndarray, num_negatives: int, hard_negatives: int
) -> tuple[np.ndarray, np.ndarray]:
    """How many hard and easy negatives each step gets (the mix, topped up, never padded)."""
    if not 0 <= hard_negatives <= num_negatives:
        raise ValueError(
            f"--hard-negatives must be in 0..{num_negatives} (the number of negatives), got {hard_negatives}"
        )
    k_hard = np.minimum(hard_negatives, hard_size)
    k_easy = np.minimum(num_negatives - k_hard, easy_size)
    k_hard = np.minimum(num_negatives - k_easy, hard_size)
    return k_hard, k_easy


def draw_negative_landmarks(
    streams: np.ndarray,
    hard_flat: np.ndarray,
    hard_start: np.ndarray,
    hard_size: np.ndarray,
    easy_flat: np.ndarray,
    easy_start: np.ndarray,
    easy_size: np.ndarray,
    num_negatives: int,
    hard_negatives: int,
) -> NegativeDraws:
    """Negative landmark ids per step from its hard and easy pools (flat arrays + start/size)."""
    rows = len(streams)
    k_hard, k_easy = negative_counts(hard_size, easy_size, num_negatives, hard_negatives)
    hard_local = draws.draw_distinct(streams, DRAW_HARD, hard_size, k_hard, width=num_negatives)
    easy_local = draws.draw_distinct(streams, DRAW_EASY, easy_size, k_easy, width=num_negatives)
    labels = np.full((rows, num_negatives), -1, dtype=np.int64)
    if num_negatives == 0:
        return NegativeDraws(labels, np.zeros((rows, 0), dtype=bool), np.zeros(rows, dtype=np.int64))
    hard_ok = hard_local >= 0
    labels[hard_ok] = hard_flat[(hard_start[:, None] + hard_local)[hard_ok]]
    cols = np.arange(num_negatives)
    easy_ok = easy_local >= 0
    r, j = np.nonzero(easy_ok)
    labels[r, k_hard[r] + j] = easy_flat[easy_start[r] + easy_local[r, j]]
    is_hard = cols[None, :] < k_hard[:, None]
    return NegativeDraws(labels, is_hard & (labels >= 0), k_hard + k_easy)
