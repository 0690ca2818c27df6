"""Which motion phrases fit which landmark, as arrays for the vectorised draws (docs/build.md, spatial fit).

Built once per build from the phrases (:class:`~syfis.builder.verbs.PhraseIndex`), the build's landmark
labels and the spatial vocabulary (:class:`syfis.motion.spatial.SpatialVocab`). For every (label,
category) the phrases a row may use form one sorted list: those whose relation fits the label; when
none of the category fits, those whose relation is object-safe ("towards", "past", "to"); when none is,
the whole category. Rows then draw an index into their list, exactly as they drew into the whole
category before (:mod:`syfis.builder.assembly`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from syfis.builder.verbs import PhraseIndex

# What the list of a (label, category) is: the fitting phrases, the object-safe fallback, or everything.
FITS, SAFE_FALLBACK, ALL_FALLBACK = 0, 1, 2


@dataclass(frozen=True)
class PhraseFit:
    """Per (label, category) the phrases a row may draw, flat; ``position[l, p]`` is p's place in the list
    of (l, category of p) or −1; ``same_verb[p]`` the phrases sharing p's head verb (−1 padded)."""

    start: np.ndarray  # (labels, categories)
    count: np.ndarray  # (labels, categories)
    flat: np.ndarray  # global phrase ids
    position: np.ndarray  # (labels, phrases)
    level: np.ndarray  # (labels, categories): FITS, SAFE_FALLBACK or ALL_FALLBACK
    same_verb: np.ndarray  # (phrases, width)
    # When each head verb's phrases are contiguous in phrase order (phrases start with their verb), the
    # phrases sharing p's verb are one block of every list: it starts at verb_skip[0][l, p] and holds
    # verb_skip[1][l, p] phrases, so the anchor's draw skips a block instead of searching (None otherwise).
    verb_skip: tuple[np.ndarray, np.ndarray] | None = None
    # An anchor's fallbacks when no phrase of another verb fits: per phrase p, the global ids (ascending,
    # −1 padded) and number of its category's phrases of another verb — object-safe ones, then any.
    anchor_fallbacks: tuple[tuple[np.ndarray, np.ndarray], ...] = ()

    @classmethod
    def build(cls, index: PhraseIndex, labels: list[str], vocab=None,
              only: dict[str, np.ndarray] | None = None) -> PhraseFit:
        """``vocab`` None: every phrase fits every label (the rows of a build without the vocabulary).

        ``only`` {label: phrase mask}: in each category where the mask holds a phrase, the label fits
        exactly those (the default rule: the empty landmark of a motion-only row takes the phrases that
        say something alone, "stairs" in UP/DOWN the climbing verbs, "go up" the stairs)."""
        only = {k: v for k, v in (only or {}).items() if k in labels}
        from syfis.motion.spatial import DEFAULT_KIND, OBJECT_SAFE, needs_a_place, relation

        n_labels, n_phrases, n_cats = max(len(labels), 1), len(index.phrases), len(index.categories)
        relations = [relation(p) for p in index.phrases]
        relation_ids = {r: i for i, r in enumerate(sorted(set(relations)))}
        rel_of = np.array([relation_ids[r] for r in relations], dtype=np.int64)
        fits_rel = np.ones((n_labels, len(relation_ids)), dtype=bool)
        is_object = np.zeros(n_labels, dtype=bool)
        if vocab is not None:
            for li, label in enumerate(labels):
                if not label.strip():
                    continue  # the empty landmark of a motion-only row: its phrases are given by ``only``
                fitting = vocab.fitting(label)
                fits_rel[li] = [r in fitting for r in relation_ids]
                is_object[li] = vocab.kind(label) == DEFAULT_KIND
        safe_rel = np.array([r in OBJECT_SAFE for r in relation_ids], dtype=bool)
        passage = np.array([needs_a_place(p) for p in index.phrases], dtype=bool)
        fit = fits_rel[:, rel_of] if n_phrases else np.zeros((n_labels, 0), dtype=bool)
        fit &= ~(is_object[:, None] & passage[None, :])  # "exit to the counter": see PASSAGE_VERBS
        safe = np.broadcast_to(safe_rel[rel_of] & ~passage, fit.shape)
        if only:
            safe = safe.copy()
            category_of = np.repeat(np.arange(n_cats), index.count)
            for label, mask in only.items():
                li, given = labels.index(label), np.bincount(category_of[mask], minlength=n_cats) > 0
                fit[li] = np.where(given[category_of], mask, fit[li])
                safe[li] = np.where(given[category_of], mask, safe[li])
        category_of = np.repeat(np.arange(n_cats), index.count)
        level = np.zeros((n_labels, n_cats), dtype=np.int8)
        usable = np.zeros_like(fit)
        for c in range(n_cats):
            cols = slice(int(index.start[c]), int(index.start[c] + index.count[c]))
            f, s = fit[:, cols], safe[:, cols]
            has_fit, has_safe = f.any(axis=1), s.any(axis=1)
            level[:, c] = np.where(has_fit, FITS, np.where(has_safe, SAFE_FALLBACK, ALL_FALLBACK))
            usable[:, cols] = np.where(has_fit[:, None], f, np.where(has_safe[:, None], s, True))
        count = np.zeros((n_labels, n_cats), dtype=np.int64)
        for c in range(n_cats):
            count[:, c] = usable[:, category_of == c].sum(axis=1)
        # The flat lists, label by label, category by category, each in phrase order (= sorted).
        flat = np.flatnonzero(usable.reshape(-1)) % max(n_phrases, 1)
        start = (np.cumsum(count.reshape(-1)) - count.reshape(-1)).reshape(n_labels, n_cats)
        rank = np.zeros_like(usable, dtype=np.int64)
        for c in range(n_cats):
            cols = category_of == c
            rank[:, cols] = np.cumsum(usable[:, cols], axis=1) - 1
        position = np.where(usable, rank, -1)
        same_verb = _same_verb(index)
        safe_phrase = safe_rel[rel_of] & ~passage if n_phrases else np.zeros(0, dtype=bool)
        fallbacks = (_other_verb(index, safe_phrase), _other_verb(index, np.ones(n_phrases, dtype=bool)))
        return cls(start, count, flat.astype(np.int64), position, level, same_verb,
                   _verb_blocks(index, usable, same_verb), fallbacks)

    def lists(self, labels: np.ndarray, category: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(start, count) of each row's list; labels −1 (no landmark) read label 0's, masked by callers."""
        lab = np.maximum(labels, 0)
        return self.start[lab, category], self.count[lab, category]

    def positions(self, labels: np.ndarray, phrases: np.ndarray) -> np.ndarray:
        """The place of each phrase id (−1 = none) in its row's list, −1 where it is not in it."""
        width = self.position.shape[1]
        base = np.maximum(labels, 0).astype(np.int64) * width
        flat = (base[:, None] if phrases.ndim == 2 else base) + np.maximum(phrases, 0)
        pos = self.position.reshape(-1)[flat]
        return np.where(phrases >= 0, pos, -1)


def _verb_blocks(index: PhraseIndex, usable: np.ndarray,
                 same_verb: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(start, length) of p's verb block in each label's list of p's category; None if blocks are split."""
    n_phrases = len(index.phrases)
    if n_phrases == 0:
        return None
    first = same_verb.max(axis=1, initial=-1)  # last id of the group (ids ascending, −1 padded)
    lo = same_verb[:, 0]
    sizes = (same_verb >= 0).sum(axis=1)
    if not ((first - lo + 1) == sizes).all():
        return None  # a verb's phrases are not contiguous: the draws search instead
    before = np.zeros((usable.shape[0], n_phrases + 1), dtype=np.int64)
    np.cumsum(usable, axis=1, out=before[:, 1:])
    cat_start = np.repeat(index.start, index.count)
    block_start = before[:, lo] - before[:, cat_start]
    block_len = before[:, first + 1] - before[:, lo]
    return block_start, block_len


def _other_verb(index: PhraseIndex, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per phrase the allowed phrases of its category with another head verb (global ids), and how many."""
    cats = np.repeat(np.arange(len(index.categories)), index.count)
    lists = [[q for q in range(int(index.start[c]), int(index.start[c] + index.count[c]))
              if allowed[q] and index.verbs[q] != index.verbs[p]]
             for p, c in enumerate(cats.tolist())]
    table = np.full((len(lists), max([len(x) for x in lists] + [1])), -1, dtype=np.int64)
    for p, q in enumerate(lists):
        table[p, : len(q)] = q
    return table, np.array([len(x) for x in lists], dtype=np.int64)


def _same_verb(index: PhraseIndex) -> np.ndarray:
    """Per phrase, the global ids of the phrases of its category with the same head verb (itself too)."""
    groups: dict[tuple[int, str], list[int]] = {}
    cats = np.repeat(np.arange(len(index.categories)), index.count)
    for p, verb in enumerate(index.verbs):
        groups.setdefault((int(cats[p]), verb), []).append(p)
    width = max((len(g) for g in groups.values()), default=1)
    out = np.full((len(index.phrases), width), -1, dtype=np.int64)
    for p, verb in enumerate(index.verbs):
        g = groups[(int(cats[p]), verb)]
        out[p, : len(g)] = g
    return out
