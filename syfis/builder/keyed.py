"""Per-key work, done once per distinct key instead of once per step.

- categories: ``syfis.motion.move_category`` per distinct (edge, agent view, arrives at goal);
- landmark sets: ``syfis.builder.sets`` per distinct (viewpoint, target view), encoded as flat
  arrays (ids into one label list) for the vectorised assembly, plus Arrow list columns per key that
  the writer gathers per step (``columns.KeyedList``).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from syfis.builder import sets
from syfis.builder.world import GraphIndex
from syfis.geometry import NUM_VIEWS

STOP = "STOP"
OK = ""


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


@dataclass
class KeyedSets:
    """Landmark sets of every distinct set key, sorted by key.

    ``reason[k]`` is "" when key k has a positive, else the named reason; label ids index ``labels``.
    """

    keys: np.ndarray
    reason: list[str]
    positive: np.ndarray  # label id, −1 when none
    fallback: np.ndarray  # bool
    hard_flat: np.ndarray
    hard_start: np.ndarray
    hard_size: np.ndarray
    easy_flat: np.ndarray
    easy_start: np.ndarray
    easy_size: np.ndarray
    labels: list[str]
    columns: dict  # name -> pyarrow ListArray per key: target_labels, target_scores, distinctive, hard, easy
    digest: str  # of every looked-up detection, so a changed landmark table invalidates resumed shards

    def rows_of(self, set_keys: np.ndarray) -> np.ndarray:
        """Row of each set key (all must be among ``keys``), through a dense table over the key space."""
        lut = self.__dict__.get("_lut")
        if lut is None:
            lut = np.full(int(self.keys.max(initial=-1)) + 1, -1, dtype=np.int32)
            lut[self.keys] = np.arange(len(self.keys), dtype=np.int32)
            self.__dict__["_lut"] = lut
        return lut[set_keys].astype(np.int64)


def keyed_sets(
    set_keys: np.ndarray, index: GraphIndex, lookup: Callable[[str, str, int], tuple | None], policy: str
) -> KeyedSets:
    """Compute the sets and the positive of each distinct (viewpoint, target view)."""
    import pyarrow as pa

    keys = np.unique(set_keys)
    label_id: dict[str, int] = {}

    def ids(labels) -> list[int]:
        return [label_id.setdefault(x, len(label_id)) for x in labels]

    reason: list[str] = []
    positive = np.full(len(keys), -1, dtype=np.int64)
    fallback = np.zeros(len(keys), dtype=bool)
    hard_flat: list[int] = []
    easy_flat: list[int] = []
    hard_size = np.zeros(len(keys), dtype=np.int64)
    easy_size = np.zeros(len(keys), dtype=np.int64)
    digest = hashlib.sha256()
    cols: dict[str, list] = {c: [] for c in ("target_labels", "target_scores", "distinctive", "hard", "easy")}
    for k, key in enumerate(keys.tolist()):
        g, t = divmod(key, NUM_VIEWS)
        scan = index.scans[index.vp_scan[g]]
        vp = index.vp_names[g]

        def view_labels(ix: int, scan: str = scan, vp: str = vp) -> tuple | None:
            found = lookup(scan, vp, ix)
            digest.update(repr((scan, vp, ix, found)).encode())
            return found

        found, pos = sets.step_positive(view_labels, index.candidate_views(g), t, policy)
        reason.append(pos.reason or OK)
        if found is None:
            for c in cols.values():
                c.append(None)
        else:
            cols["target_labels"].append(found.target)
            cols["target_scores"].append(found.target_scores)
            cols["distinctive"].append(found.distinctive)
            cols["hard"].append(found.hard)
            cols["easy"].append(found.easy)
        if pos.landmark is not None:
            positive[k] = ids([pos.landmark])[0]
            fallback[k] = pos.fallback
            hard_flat.extend(ids(pos.hard_pool))
            easy_flat.extend(ids(pos.easy_pool))
            hard_size[k] = len(pos.hard_pool)
            easy_size[k] = len(pos.easy_pool)
    hard_start = np.r_[0, np.cumsum(hard_size)[:-1]].astype(np.int64) if len(keys) else hard_size
    easy_start = np.r_[0, np.cumsum(easy_size)[:-1]].astype(np.int64) if len(keys) else easy_size
    columns = {
        name: pa.array(values, pa.list_(pa.float32() if name == "target_scores" else pa.string()))
        for name, values in cols.items()
    }
    return KeyedSets(
        keys,
        reason,
        positive,
        fallback,
        np.array(hard_flat, dtype=np.int64),
        hard_start,
        hard_size,
        np.array(easy_flat, dtype=np.int64),
        easy_start,
        easy_size,
        list(label_id),
        columns,
        digest.hexdigest(),
    )
