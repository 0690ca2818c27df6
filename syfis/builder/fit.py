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

    @classmethod
    def build(cls, index: PhraseIndex, labels: list[str], vocab=None) -> PhraseFit:
        """``vocab`` None: every phrase fits every label (the rows of a build without the vocabulary)."""
        from syfis.motion.spatial import OBJECT_SAFE, relation

        n_labels, n_phrases, n_cats = max(len(labels), 1), len(index.phrases), len(index.categories)
        relations = [relation(p) for p in index.phrases]
        relation_ids = {r: i for i, r in enumerate(sorted(set(relations)))}
        rel_of = np.array([relation_ids[r] for r in relations], dtype=np.int64)
        fits_rel = np.ones((n_labels, len(relation_ids)), dtype=bool)
        if vocab is not None:
            for li, label in enumerate(labels):
                fitting = vocab.fitting(label)
                fits_rel[li] = [r in fitting for r in relation_ids]
        safe_rel = np.array([r in OBJECT_SAFE for r in relation_ids], dtype=bool)
        fit = fits_rel[:, rel_of] if n_phrases else np.zeros((n_labels, 0), dtype=bool)
        safe = np.broadcast_to(safe_rel[rel_of], fit.shape)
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
        return cls(start, count, flat.astype(np.int64), position, level, _same_verb(index))

    def lists(self, labels: np.ndarray, category: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(start, count) of each row's list; labels −1 (no landmark) read label 0's, masked by callers."""
        lab = np.maximum(labels, 0)
        return self.start[lab, category], self.count[lab, category]

    def positions(self, labels: np.ndarray, phrases: np.ndarray) -> np.ndarray:
        """The place of each phrase id (−1 = none) in its row's list, −1 where it is not in it."""
        lab = np.maximum(labels, 0)[:, None] if phrases.ndim == 2 else np.maximum(labels, 0)
        pos = self.position[lab, np.maximum(phrases, 0)]
        return np.where(phrases >= 0, pos, -1)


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
