"""The landmark sets of :mod:`.sets` for every distinct key at once, on label ids (stage 2 of a build).

A key is (viewpoint g, target view t). :func:`.sets.step_positive` computes one key in Python sets;
with every view labelled (CLIP top-k) a million paths meet ~33k keys over ~38k views, and that loop
took ~2 s of the build's serial part. Here the same rules run as array operations:

- each distinct view is looked up once and its labels become ids, numbered in sorted label order,
  deduplicated in rank order (a repeated label keeps its first score, as :func:`.sets.landmark_sets`);
- O of a key is a sorted array of ``key * L + label`` pairs; T ∩ O, T ∖ O are T's elements (in rank
  order) that are / are not in it, and O ∖ T is O's pairs not in T — ascending ids, i.e. sorted labels;
- the positive, the fallback and the pools follow :func:`.sets.choose_positive`.
"""

from __future__ import annotations

import hashlib
import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from syfis.builder import sets
from syfis.builder.world import GraphIndex
from syfis.world.geometry import NUM_VIEWS

OK = ""


def segments(start: np.ndarray, size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For segments ``[start, start + size)`` of a flat array: each element's segment and position."""
    size = np.asarray(size, dtype=np.int64)
    owner = np.repeat(np.arange(len(size), dtype=np.int64), size)
    ends = np.cumsum(size)
    total = int(ends[-1]) if len(ends) else 0
    pos = np.arange(total, dtype=np.int64) + np.repeat(start - (ends - size), size)
    return owner, pos


@dataclass(frozen=True)
class OtherViews:
    """The views of a key's other candidates (not in the target view), distinct: grouped by key in key
    order, ascending within a key — the order :func:`.sets.other_views` gives."""

    owner: np.ndarray  # key index
    view: np.ndarray  # 0..35


def other_views(g: np.ndarray, t: np.ndarray, cand_start: np.ndarray, cand_count: np.ndarray,
                edge_view: np.ndarray) -> OtherViews:
    owner, pos = segments(cand_start[g], cand_count[g])
    view = edge_view[pos].astype(np.int64)
    keep = view != t[owner]
    pair = np.unique(owner[keep] * NUM_VIEWS + view[keep])
    o, v = np.divmod(pair, NUM_VIEWS)
    return OtherViews(o, v)


@dataclass(frozen=True)
class ViewLabels:
    """The looked-up views (sorted global view ids ``g * 36 + ix``) and their deduplicated label ids."""

    gview: np.ndarray
    detected: np.ndarray  # bool per view: False where the lookup gave None
    start: np.ndarray
    size: np.ndarray
    label: np.ndarray  # flat label ids, rank order within a view, each label once
    score: np.ndarray  # flat float64, the label's first score
    names: list[str]  # label id -> label, sorted
    lookup_text: list[bytes]  # per view: what the lookup digest hashes (see :meth:`digest`)

    @classmethod
    def looked_up(cls, keys: np.ndarray, others: OtherViews, index: GraphIndex,
                  lookup: Callable[[str, str, int], tuple | None]) -> ViewLabels:
        g = keys // NUM_VIEWS
        gview = np.unique(np.concatenate([keys, g[others.owner] * NUM_VIEWS + others.view]))
        found_all: list[tuple | None] = []
        texts: list[bytes] = []
        for gv in gview.tolist():
            gi, ix = divmod(gv, NUM_VIEWS)
            scan, vp = index.scans[index.vp_scan[gi]], index.vp_names[gi]
            found = lookup(scan, vp, ix)
            texts.append(repr((scan, vp, ix, found)).encode())
            found_all.append(found)
        present = [found for found in found_all if found is not None]
        sizes = np.fromiter(map(len, (found[0] for found in present)), dtype=np.int64, count=len(present))
        if not np.array_equal(sizes, np.fromiter(map(len, (found[1] for found in present)), dtype=np.int64,
                                                   count=len(present))):
            raise ValueError("a landmark detection has not as many scores as labels")
        flat = list(itertools.chain.from_iterable(found[0] for found in present))
        names = sorted(set(flat))
        id_of = {name: i for i, name in enumerate(names)}
        label = np.fromiter(map(id_of.__getitem__, flat), dtype=np.int64, count=len(flat))
        score = np.fromiter(itertools.chain.from_iterable(found[1] for found in present), dtype=np.float64,
                            count=len(flat))
        detected = np.fromiter((found is not None for found in found_all), dtype=bool, count=len(found_all))
        # Each label once per view, at its first place (rank order, first score): sets.landmark_sets' rule.
        view = np.repeat(np.flatnonzero(detected), sizes)
        _, first = np.unique(view * max(1, len(names)) + label, return_index=True)
        first.sort()
        size = np.bincount(view[first], minlength=len(gview)).astype(np.int64)
        return cls(gview, detected, np.cumsum(size) - size, size, label[first], score[first], names, texts)

    def row_of(self, gview: np.ndarray) -> np.ndarray:
        return np.searchsorted(self.gview, gview)

    def digest(self, keys: np.ndarray, others: OtherViews) -> str:
        """SHA-256 of ``repr((scan, viewpoint, ix, detection))`` of every lookup, in the order
        :func:`.sets.step_positive` makes them key by key (target first, then the other views until
        the first one never detected) — the build's fingerprint of the landmark table it used."""
        n = len(keys)
        g = keys // NUM_VIEWS
        owner = np.concatenate([np.arange(n, dtype=np.int64), others.owner])
        rows = np.concatenate([self.row_of(keys), self.row_of(g[others.owner] * NUM_VIEWS + others.view)])
        order = np.argsort(owner, kind="stable")  # per key: its target, then its other views in order
        owner, rows = owner[order], rows[order]
        missing = ~self.detected[rows]
        missed_before = np.cumsum(missing) - missing
        first_slot = np.searchsorted(owner, np.arange(n))
        looked = missed_before == missed_before[first_slot][owner]  # no miss earlier in this key
        digest = hashlib.sha256()
        digest.update(b"".join(map(self.lookup_text.__getitem__, rows[looked].tolist())))
        return digest.hexdigest()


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


def _contains(sorted_values: np.ndarray, values: np.ndarray) -> np.ndarray:
    at = np.searchsorted(sorted_values, values)
    hit = at < len(sorted_values)
    hit[hit] = sorted_values[at[hit]] == values[hit]
    return hit


def _first_per_key(key: np.ndarray, value: np.ndarray, n: int) -> np.ndarray:
    """The first ``value`` of each key (``key`` grouped), −1 for a key without any."""
    out = np.full(n, -1, dtype=np.int64)
    present, first = np.unique(key, return_index=True)
    out[present] = value[first]
    return out


def _sizes(owner: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    size = np.bincount(owner, minlength=n).astype(np.int64)
    return np.cumsum(size) - size, size


def _list_column(owner: np.ndarray, values, n: int, null: np.ndarray):
    import pyarrow as pa

    offsets = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(np.bincount(owner, minlength=n), out=offsets[1:])
    return pa.ListArray.from_arrays(pa.array(offsets), values, mask=pa.array(null) if null.any() else None)


def label_arrays(names: list[str], group=None, salience=None) -> tuple[np.ndarray, np.ndarray]:
    """Per label id: its synonym group's id (``group(label)``: equal = the same object; default: itself)
    and its salience (``salience(label)``, higher first; default 0 for all: rank order decides)."""
    if group is None:
        group_id = np.arange(len(names), dtype=np.int64)
    else:
        ids: dict[str, int] = {}
        group_id = np.array([ids.setdefault(group(x), len(ids)) for x in names], dtype=np.int64)
    value = np.zeros(len(names)) if salience is None else np.array([salience(x) for x in names], dtype=float)
    return group_id, value


def key_sets(keys: np.ndarray, others: OtherViews, views: ViewLabels, policy: str, group=None,
             salience=None) -> KeyedSets:
    """The :class:`KeyedSets` of the sorted distinct ``keys``.

    ``group`` (label -> synonym group) makes set membership a matter of groups: a label is distinctive
    when no other view shows its group, and no pool holds the positive's group. ``salience`` (label ->
    prior) picks, among the distinctive labels (or T under ``top1``), the most salient one, rank order
    breaking ties. Without them (the paper's rule) labels are their own groups and rank order decides.
    """
    import pyarrow as pa

    n, width = len(keys), max(1, len(views.names))
    gid, value = label_arrays(views.names, group, salience)
    g = keys // NUM_VIEWS
    target = views.row_of(keys)
    other = views.row_of(g[others.owner] * NUM_VIEWS + others.view)
    target_ok = views.detected[target]
    candidate_missing = np.bincount(others.owner[~views.detected[other]], minlength=n) > 0
    has_sets = target_ok & ~candidate_missing

    # T: the target view's labels (deduplicated, rank order), for the keys whose views were all detected.
    t_key, t_pos = segments(views.start[target], np.where(has_sets, views.size[target], 0))
    t_label, t_score = views.label[t_pos], views.score[t_pos]
    # O: the other views' labels, as sorted distinct (key, label) pairs; membership is by group.
    o_keep = has_sets[others.owner]
    o_key, o_pos = segments(views.start[other[o_keep]], views.size[other[o_keep]])
    o_pair = np.unique(others.owner[o_keep][o_key] * width + views.label[o_pos])
    ok_key, ok_label = np.divmod(o_pair, width)
    in_o = _contains(np.unique(ok_key * width + gid[ok_label]), t_key * width + gid[t_label])
    easy_pair = o_pair[~_contains(np.sort(t_key * width + gid[t_label]), ok_key * width + gid[ok_label])]
    e_key, e_label = np.divmod(easy_pair, width)

    # The positive (sets.choose_positive): T ∖ O's first label, else under top1 T's first (a fallback).
    has_t = np.bincount(t_key, minlength=n) > 0
    d_key = t_key[~in_o]
    n_distinctive = np.bincount(d_key, minlength=n)
    # Most salient first, rank order among equals (a stable sort of T by key, then −salience).
    order = np.lexsort((-value[t_label], t_key)) if salience is not None else np.arange(len(t_key))
    first_label = _first_per_key(t_key[order], t_label[order], n)
    first_distinctive = _first_per_key(t_key[order][~in_o[order]], t_label[order][~in_o[order]], n)
    chosen = has_sets & has_t & ((n_distinctive > 0) | (policy == "top1"))
    fallback = chosen & (n_distinctive == 0)
    positive = np.where(chosen, np.where(fallback, first_label, first_distinctive), -1)
    reason = np.full(n, OK, dtype=object)
    reason[has_sets & has_t & ~chosen] = sets.REASON_NO_DISTINCTIVE
    reason[has_sets & ~has_t] = sets.REASON_NO_LANDMARKS
    reason[target_ok & candidate_missing] = sets.REASON_CANDIDATE_NOT_DETECTED
    reason[~target_ok] = sets.REASON_VIEW_NOT_DETECTED

    # Pools: T ∩ O (less the fallback's own label) and O ∖ T, of the keys with a positive.
    own = gid[np.maximum(positive, 0)]  # the positive's group: never among its negatives
    hard = in_o & chosen[t_key] & (gid[t_label] != own[t_key])
    h_key, h_label = t_key[hard], t_label[hard]
    easy = chosen[e_key] & (gid[e_label] != own[e_key])
    p_key = np.flatnonzero(chosen)

    # Label ids of the positives and pools in first-use order (key by key: positive, hard, easy).
    seq_key = np.concatenate([p_key, h_key, e_key[easy]])
    seq_section = np.concatenate([np.zeros(len(p_key), np.int64), np.ones(len(h_key), np.int64),
                                  np.full(int(easy.sum()), 2, np.int64)])
    seq_label = np.concatenate([positive[p_key], h_label, e_label[easy]])
    seq = seq_label[np.argsort(seq_key * 3 + seq_section, kind="stable")]
    used, first = np.unique(seq, return_index=True)
    used = used[np.argsort(first)]
    remap = np.full(width, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    hard_start, hard_size = _sizes(h_key, n)
    easy_start, easy_size = _sizes(e_key[easy], n)

    names = pa.array(views.names, pa.string())
    null = ~has_sets
    columns = {
        "target_labels": _list_column(t_key, names.take(pa.array(t_label)), n, null),
        "target_scores": _list_column(t_key, pa.array(t_score.astype(np.float32)), n, null),
        "distinctive": _list_column(d_key, names.take(pa.array(t_label[~in_o])), n, null),
        "hard": _list_column(t_key[in_o], names.take(pa.array(t_label[in_o])), n, null),
        "easy": _list_column(e_key, names.take(pa.array(e_label)), n, null),
    }
    return KeyedSets(
        keys,
        reason.tolist(),
        np.where(positive >= 0, remap[np.maximum(positive, 0)], -1),
        fallback,
        remap[h_label],
        hard_start,
        hard_size,
        remap[e_label[easy]],
        easy_start,
        easy_size,
        [views.names[i] for i in used.tolist()],
        columns,
        views.digest(keys, others),
    )
