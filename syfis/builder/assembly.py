"""Assembly of a step's triplet (docs/design.md §6), vectorised over all steps of a chunk.

Per step: the positive's phrase is drawn from the step's category among the phrases whose spatial
word fits the step's landmark (:mod:`syfis.builder.fit`), without repeating inside the trajectory
while unused ones remain; the anchor uses the same landmark with a fitting phrase whose *head verb*
differs from the positive's; each of the N negatives pairs a negative landmark with a phrase of the
same category that fits *that* landmark (distinct from the positive's and the anchor's while enough
exist). The negative landmarks are therefore drawn first.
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
from syfis.builder.fit import FITS, PhraseFit
from syfis.builder.verbs import PhraseIndex

DRAW_POSITIVE = 0
DRAW_ANCHOR = 1
DRAW_NEGATIVE_VERBS = 2
DRAW_HARD = 100
DRAW_EASY = 200
MAX_NEGATIVES = 98


@dataclass(frozen=True)
class VerbDraws:
    """Global phrase indices (−1 = none) of the positive, the anchor and each negative, and where a
    phrase was drawn from a fallback list because no phrase of the category fits its landmark."""

    positive: np.ndarray
    anchor: np.ndarray
    negatives: np.ndarray  # (rows, N)
    positive_fallback: np.ndarray  # (rows,) bool
    anchor_fallback: np.ndarray  # (rows,) bool
    negative_fallback: np.ndarray  # (rows, N) bool

    def fallbacks(self) -> int:
        """How many phrases were drawn from a fallback list (positives, anchors and negatives)."""
        return int(self.positive_fallback.sum() + self.anchor_fallback.sum() + self.negative_fallback.sum())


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
    fit: PhraseFit | None = None,
    label: np.ndarray | None = None,
    negative_labels: np.ndarray | None = None,
) -> VerbDraws:
    """Phrases of positive, anchor and negatives for every step (indices into ``index.phrases``).

    With ``fit``, each draw is among the phrases that fit its landmark: the positive's and the anchor's
    fit ``label`` (the row's landmark id), negative i's fits ``negative_labels[:, i]``. Without it every
    phrase of the category fits every landmark.
    """
    if not 0 <= num_negatives <= MAX_NEGATIVES:
        raise ValueError(f"the number of negatives must be in 0..{MAX_NEGATIVES}, got {num_negatives}")
    rows = len(category)
    if fit is None:
        fit, label, negative_labels = PhraseFit.build(index, [""]), None, None
    label = np.zeros(rows, dtype=np.int64) if label is None else np.asarray(label, dtype=np.int64)
    negative_given = negative_labels is not None
    if negative_labels is None:
        negative_labels = np.repeat(label[:, None], num_negatives, axis=1)
    weight = index.weight  # None: uniform draws (the paper rule), else tempered R2R frequencies
    cum = None if weight is None else draws.flat_cumulative(weight, fit.flat)
    start, n = fit.lists(label, category)
    group = traj.astype(np.int64) * len(index.categories) + category
    pos_local = _draw_positive(fit, label, group, step, start, n, streams, cum)
    has_phrase = pos_local >= 0
    positive = np.where(has_phrase, fit.flat[start + np.maximum(pos_local, 0)], -1)

    # The anchor: the u-th phrase of the positive's list whose head verb differs from the positive's.
    safe_pos = np.maximum(positive, 0)
    if weight is not None:
        other = _draw_anchor_weighted(fit, label, safe_pos, has_phrase, start, n, streams, cum)
        n_other = np.where(other >= 0, 1, 0)
    elif fit.verb_skip is not None:  # the positive's verb is one block of the list: skip it
        skip_flat = np.maximum(label, 0) * fit.position.shape[1] + safe_pos
        skip_start, skip_len = (a.reshape(-1)[skip_flat] for a in fit.verb_skip)
        n_other = np.where(has_phrase, n - skip_len, 0)
        u = draws.randint(streams, DRAW_ANCHOR, n_other)
        other = u + np.where(u >= skip_start, skip_len, 0)
    else:
        same = fit.positions(label, fit.same_verb[safe_pos])
        n_other = np.where(has_phrase, n - (same >= 0).sum(axis=1), 0)
        u = draws.randint(streams, DRAW_ANCHOR, n_other)
        other = draws.nth_unused(u, same)
    anchor_local = np.where(n_other > 0, other, -1)
    anchor = np.where(anchor_local >= 0, fit.flat[start + np.maximum(anchor_local, 0)], -1)
    fallback = has_phrase & (fit.level[np.maximum(label, 0), category] != FITS)
    anchor_fallback = fallback & (anchor >= 0)
    # No phrase of another verb fits the landmark: one of another verb whose relation is object-safe,
    # else any of another verb (what every anchor was before the fit); counted as fallbacks.
    lost = has_phrase & (anchor < 0)
    for table, count in fit.anchor_fallbacks:
        need = np.flatnonzero(lost & (count[safe_pos] > 0))
        if need.size:
            if weight is None:
                u = draws.randint(streams[need], DRAW_ANCHOR, count[safe_pos[need]])
            else:
                ids = table[safe_pos[need]]
                u = draws.weighted_index(draws.uniform(streams[need], DRAW_ANCHOR),
                                         np.where(ids >= 0, weight[np.maximum(ids, 0)], 0.0))
            anchor[need] = table[safe_pos[need], u]
            anchor_fallback[need] = True
            lost[need] = False

    negatives = np.full((rows, num_negatives), -1, dtype=np.int64)
    for i in range(num_negatives):
        # Only rows with an i-th negative landmark (left-aligned: the later ones have none either) draw
        # its phrase; the others' phrases were never written (most rows of a default-rule build).
        at = np.flatnonzero(negative_labels[:, i] >= 0) if negative_given else np.arange(rows)
        neg_label = np.where(negative_labels[at, i] >= 0, negative_labels[at, i], label[at])
        neg_start, m = fit.lists(neg_label, category[at])
        taken = np.concatenate([positive[at, None], anchor[at, None], negatives[at, :i]], axis=1)
        # Avoid all earlier phrases while the list has enough; the positive's is avoided longest.
        avoid = _compact_first(fit.positions(neg_label, taken), np.maximum(m - 1, 0))
        if weight is None:
            avail = m - (avoid >= 0).sum(axis=1)
            pick = draws.nth_unused(draws.randint(streams[at], DRAW_NEGATIVE_VERBS + i, avail), avoid)
        else:
            u = draws.uniform(streams[at], DRAW_NEGATIVE_VERBS + i)
            pick = np.maximum(draws.weighted_unused(u, cum, neg_start, m, _distinct(avoid)), 0)
        pick = np.minimum(pick, np.maximum(m - 1, 0))  # repeats in ``taken`` (a tiny list) must not overrun
        negatives[at, i] = np.where(has_phrase[at] & (m > 0), fit.flat[neg_start + pick], -1)
    neg_fallback = fit.level[np.maximum(negative_labels, 0), category[:, None]] != FITS
    return VerbDraws(positive, anchor, negatives, fallback, anchor_fallback,
                     (negatives >= 0) & (negative_labels >= 0) & neg_fallback)


def _draw_anchor_weighted(fit: PhraseFit, label: np.ndarray, safe_pos: np.ndarray, has_phrase: np.ndarray,
                          start: np.ndarray, n: np.ndarray, streams: np.ndarray,
                          cum: np.ndarray) -> np.ndarray:
    """The anchor's place in the positive's list by weight among the phrases of another head verb; −1 none."""
    u, n = draws.uniform(streams, DRAW_ANCHOR), np.where(has_phrase, n, 0)
    if fit.verb_skip is not None:  # the positive's verb is one block of the list
        skip_flat = np.maximum(label, 0) * fit.position.shape[1] + safe_pos
        block = tuple(a.reshape(-1)[skip_flat] for a in fit.verb_skip)
        return draws.weighted_unused(u, cum, start, n, block=block)
    return draws.weighted_unused(u, cum, start, n, fit.positions(label, fit.same_verb[safe_pos]))


def _draw_positive(fit: PhraseFit, label: np.ndarray, group: np.ndarray, order: np.ndarray, start: np.ndarray,
                   n: np.ndarray, streams: np.ndarray, cum: np.ndarray | None = None) -> np.ndarray:
    """Per row a place in its list, not repeating a phrase of its trajectory and category while unused ones
    fit: the j-th visit of a group avoids the most recent of the group's earlier picks that are in its
    list — as many as it has drawn from that list in the current cycle — so that with one list for all
    rows this is :func:`~syfis.builder.draws.draw_without_repeats`' cycle. Rows with an empty list: −1.
    With ``cum`` (:func:`~syfis.builder.draws.flat_cumulative`), the pick among the unused places is by
    weight (sequential weighted sampling without replacement), else uniform.
    """
    rows = len(group)
    picks = np.full(rows, -1, dtype=np.int64)
    if rows == 0:
        return picks
    perm, occ = draws.group_visits(group, order)
    n_sorted, lab_sorted, start_sorted = n[perm], label[perm], start[perm]
    picked_global = np.full(rows, -1, dtype=np.int64)  # in sorted order
    picked_local = np.full(rows, -1, dtype=np.int64)
    for j in range(int(occ.max()) + 1):
        at = np.flatnonzero((occ == j) & (n_sorted > 0))
        if at.size == 0:
            continue
        nj = n_sorted[at]
        prior = np.stack([picked_global[at - 1 - t] for t in range(j)], axis=1) if j else \
            np.zeros((at.size, 0), dtype=np.int64)  # most recent first
        places = fit.positions(lab_sorted[at], prior)
        in_list = places >= 0
        used = in_list.sum(axis=1) % nj  # how far the current cycle of this list has come
        keep = in_list & (np.cumsum(in_list, axis=1) <= used[:, None])
        avoid = _distinct(np.where(keep, places, -1))
        if cum is None:
            u = draws.randint(streams[perm[at]], DRAW_POSITIVE, nj - (avoid >= 0).sum(axis=1))
            picked_local[at] = draws.nth_unused(u, avoid)
        else:
            u = draws.uniform(streams[perm[at]], DRAW_POSITIVE)
            picked_local[at] = draws.weighted_unused(u, cum, start_sorted[at], nj, avoid)
        picked_global[at] = fit.flat[start_sorted[at] + picked_local[at]]
    picks[perm] = picked_local
    return picks


def _distinct(values: np.ndarray) -> np.ndarray:
    """Each row's values with repeats (after their first occurrence) set to −1."""
    out = values.copy()
    for col in range(1, values.shape[1]):
        repeat = (values[:, :col] == values[:, col:col + 1]).any(axis=1)
        out[:, col] = np.where(repeat, -1, values[:, col])
    return out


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
