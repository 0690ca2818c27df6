"""Motion phrases as flat arrays: one global index per (category, phrase), for vectorised draws."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PhraseIndex:
    """All phrases of all categories, category by category, each category's phrases sorted.

    ``start[c]``/``count[c]`` delimit category c in ``phrases``; ``other_verb[p]`` lists (as offsets
    inside p's category, ascending, −1 padded) the phrases whose head verb differs from p's — the
    anchor candidates of a positive that uses p; ``other_verb_count[p]`` is how many there are.
    """

    categories: tuple[str, ...]
    phrases: tuple[str, ...]
    verbs: tuple[str, ...]
    start: np.ndarray
    count: np.ndarray
    other_verb: np.ndarray
    other_verb_count: np.ndarray
    # Which spatial words fit which landmark (syfis.motion.spatial.SpatialVocab); None: every phrase fits.
    spatial: object = None
    # Per phrase, the text it says without a landmark ("turn left" for "turn left towards"), or None when
    # it needs one ("walk past"): what a motion-only row says (syfis.builder.selection).
    standalone: tuple = ()
    # Per phrase its draw weight (tempered R2R frequency, syfis.builder.keytables.tempered_weights);
    # None: the draws are uniform (the paper rule).
    weight: np.ndarray | None = None

    def category_id(self, name: str) -> int:
        return self.categories.index(name)

    @classmethod
    def build(
        cls,
        categories: Sequence[str],
        phrases_of: Callable[[str], Sequence[str]],
        verb_of: Callable[[str], str],
        spatial: object = None,
    ) -> PhraseIndex:
        phrases: list[str] = []
        start, count = [], []
        for cat in categories:
            own = sorted(set(phrases_of(cat)))
            start.append(len(phrases))
            count.append(len(own))
            phrases.extend(own)
        verbs = [verb_of(p) for p in phrases]
        width = max(count, default=0)
        other = np.full((len(phrases), max(width, 1)), -1, dtype=np.int64)
        other_count = np.zeros(len(phrases), dtype=np.int64)
        for c in range(len(categories)):
            s, n = start[c], count[c]
            for i in range(n):
                offs = [j for j in range(n) if verbs[s + j] != verbs[s + i]]
                other[s + i, : len(offs)] = offs
                other_count[s + i] = len(offs)
        return cls(
            tuple(categories),
            tuple(phrases),
            tuple(verbs),
            np.array(start, dtype=np.int64),
            np.array(count, dtype=np.int64),
            other,
            other_count,
            spatial,
        )
