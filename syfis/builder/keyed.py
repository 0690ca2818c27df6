"""Per-key work, done once per distinct key instead of once per step.

- categories: ``syfis.motion.move_category`` per distinct (edge, agent view, arrives at goal);
- landmark sets: the rules of ``syfis.builder.sets`` for every distinct (viewpoint, target view) at
  once (:mod:`.setarrays`), encoded as flat arrays (ids into one label list) for the vectorised
  assembly, plus Arrow list columns per key that the writer gathers per step (``columns.KeyedList``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from syfis.builder import setarrays, sets
from syfis.builder.setarrays import OK, KeyedSets
from syfis.builder.world import GraphIndex
from syfis.world.geometry import NUM_VIEWS

STOP = "STOP"
__all__ = ["OK", "KeyedSets", "keyed_sets", "move_categories", "views_of_keys"]


def move_categories(
    move_keys: np.ndarray, index: GraphIndex, rule, categories: tuple[str, ...]
) -> np.ndarray:
    """Category id of each step (STOP where ``move_keys`` is −1): ``move_category`` of each distinct
    key, computed for all keys at once on the index's edge arrays (the candidates' geometry)."""
    from syfis.motion.rules import CATEGORIES, move_category_ids

    uniq, inverse = np.unique(move_keys, return_inverse=True)
    moves = uniq >= 0
    rest, arrives = np.divmod(uniq[moves], 2)
    edge, agent_view = np.divmod(rest, NUM_VIEWS)
    cat = move_category_ids(index.edge_heading[edge], index.edge_elevation[edge], index.edge_view[edge],
                            agent_view, arrives.astype(bool), rule)
    to_ours = np.array([categories.index(c) for c in CATEGORIES], dtype=np.int64)  # any order of `categories`
    ids = np.full(len(uniq), categories.index(STOP), dtype=np.int64)
    ids[moves] = to_ours[cat]
    return ids[inverse.reshape(-1)]


def views_of_keys(set_keys: np.ndarray, index: GraphIndex) -> list[tuple[str, str, int]]:
    """The views the landmark sets of ``set_keys`` look at: the target view and every candidate's view."""
    views: set[tuple[str, str, int]] = set()
    for key in np.unique(set_keys).tolist():
        g, t = divmod(key, NUM_VIEWS)
        scan = index.scans[index.vp_scan[g]]
        vp = index.vp_names[g]
        views.add((scan, vp, t))
        views.update((scan, vp, v) for v in index.candidate_views(g))
    return sorted(views)


def keyed_sets(
    set_keys: np.ndarray, index: GraphIndex, lookup: Callable[[str, str, int], tuple | None], policy: str,
    group=None, salience=None,
) -> KeyedSets:
    """The sets and the positive of each distinct (viewpoint, target view), as :mod:`.sets` defines them.

    Vectorised over the keys (:mod:`.setarrays`): ``lookup`` is called once per distinct view, and
    the sets are computed on label ids (numbered in sorted label order, so "sorted" easy negatives are
    ascending ids). ``tests/test_build_sets.py`` checks every field against :func:`.sets.step_positive`
    key by key.
    """
    sets.check_policy(policy)
    keys = np.unique(set_keys)
    g, t = np.divmod(keys, NUM_VIEWS)
    others = setarrays.other_views(g, t, index.cand_start, index.cand_count, index.edge_view)
    views = setarrays.ViewLabels.looked_up(keys, others, index, lookup)
    return setarrays.key_sets(keys, others, views, policy, group, salience)
