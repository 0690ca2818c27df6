"""Vectorised, stable random draws for millions of steps at once (docs/design.md §6).

Every step owns a random stream keyed by ``blake2b(seed, split, traj_id)`` (``syfis.runtime.determinism.
stable_seed``) and its step index, mixed with splitmix64. Draw number ``d`` of a step is a pure
function of (seed, split, traj_id, step, d), so rows are identical for any number of workers or
shards and under any ``PYTHONHASHSEED``. The draws are counter-based rather than one seeded
``random.Random`` per step (~5 µs each, half a minute at PREVALENT scale): numpy passes over whole
columns.

Choices are always indices into sorted (or rank-ordered) lists, never into sets.
"""

from __future__ import annotations

import numpy as np

from syfis.runtime.determinism import stable_seed

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_BIG = np.iinfo(np.int64).max


def splitmix64(x: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser of ``x + golden`` (uint64 arithmetic wraps, as intended)."""
    with np.errstate(over="ignore"):
        z = np.asarray(x, dtype=np.uint64) + _GOLDEN
        z = (z ^ (z >> np.uint64(30))) * _MIX1
        z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


def trajectory_keys(
    seed: int, split: str, traj_ids: list[str], numbers: np.ndarray | None = None
) -> np.ndarray:
    """One uint64 key per trajectory, a pure function of (seed, split, traj_id).

    When every id of the list is a plain decimal integer (R2R, PREVALENT and ``syfis paths`` ids), the
    key is splitmix64(blake2b(seed, split) ^ splitmix64(id)) — one vectorised pass instead of a million
    blake2b calls; otherwise each id gets blake2b(seed, split, traj_id). A build reads one file, so all
    ids of a split take the same branch. ``numbers`` is ``numeric_ids(traj_ids)`` when the caller has it.
    """
    from syfis.builder.ids import numeric_ids

    ints = numeric_ids(traj_ids) if numbers is None else numbers
    if ints is None:
        return np.fromiter(
            (stable_seed(seed, split, t) for t in traj_ids), dtype=np.uint64, count=len(traj_ids)
        )
    base = np.uint64(stable_seed(seed, split, "syfis.trajectory"))
    return splitmix64(base ^ splitmix64(ints.astype(np.uint64)))


def step_streams(traj_keys: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """The stream of each step from its trajectory's key and its step index."""
    return splitmix64(np.asarray(traj_keys, dtype=np.uint64) ^ splitmix64(np.asarray(steps, dtype=np.uint64)))


def uniform(streams: np.ndarray, draw: int) -> np.ndarray:
    """Draw number ``draw`` of every stream as a float in [0, 1) (53 random bits)."""
    with np.errstate(over="ignore"):
        bits = splitmix64(streams + np.uint64(draw + 1) * _GOLDEN)
    return (bits >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


def randint(streams: np.ndarray, draw: int, n: np.ndarray) -> np.ndarray:
    """A uniform integer in [0, n) per stream; 0 where n ≤ 0 (callers mask those rows)."""
    n = np.asarray(n, dtype=np.int64)
    out = np.floor(uniform(streams, draw) * np.maximum(n, 1)).astype(np.int64)
    return np.minimum(out, np.maximum(n - 1, 0))


def weighted_index(u: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Per row the column whose share of the row's total weight holds ``u`` (inverse CDF); −1 where the
    row's weights are all 0.

    ``weights`` is (rows, k), non-negative; a column of weight 0 is never picked (an unused or excluded
    value). With the used values' weights set to 0, repeated draws are sequential weighted sampling
    without replacement: p(i) = w_i / Σ unused w.
    """
    if weights.shape[1] == 0:
        return np.full(len(u), -1, dtype=np.int64)
    cum = np.cumsum(weights, axis=1)
    total = cum[:, -1]
    pick = (cum <= (np.asarray(u) * total)[:, None]).sum(axis=1)
    # u·total can round up to the total: the pick is then the last column of positive weight.
    last = weights.shape[1] - 1 - np.argmax(weights[:, ::-1] > 0, axis=1)
    return np.where(total > 0, np.minimum(pick, last), -1).astype(np.int64)


# Weights become integers (1 = 2^16 units) so that the cumulative sums below are exact: a draw never lands
# on the edge of an excluded phrase by rounding.
WEIGHT_UNITS = 1 << 16


def flat_cumulative(weight: np.ndarray, flat: np.ndarray) -> np.ndarray:
    """cum[i] = the integer weight of the flat list entries before i (``flat`` holds phrase ids): (F + 1,)."""
    units = np.maximum(np.rint(np.asarray(weight, dtype=np.float64) * WEIGHT_UNITS), 1).astype(np.int64)
    return np.r_[np.int64(0), np.cumsum(units[flat])] if len(flat) else np.zeros(1, dtype=np.int64)


def weighted_unused(u: np.ndarray, cum: np.ndarray, start: np.ndarray, n: np.ndarray,
                    excluded: np.ndarray | None = None,
                    block: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Per row a place in its list [start, start + n) of the flat lists, drawn with p ∝ weight among the
    places not excluded; −1 where none is left.

    ``cum`` is :func:`flat_cumulative`. ``excluded`` (rows, k): distinct places, −1 = none; ``block``
    (first place, length): one run of excluded places (the anchor's: the positive's verb). The draw
    ``u`` picks a point of the unused weight; walking the excluded places in ascending order and
    stepping past each one that starts at or before it maps the point back to the whole list (the
    weighted :func:`nth_unused`), where a binary search finds its place.
    """
    start, n = np.asarray(start, dtype=np.int64), np.asarray(n, dtype=np.int64)
    last = len(cum) - 1
    base = cum[start]

    def span(place: np.ndarray, length) -> tuple[np.ndarray, np.ndarray]:  # (weight before, weight of)
        lo = cum[np.minimum(start + place, last)]
        return lo - base, cum[np.minimum(start + place + length, last)] - lo

    total = cum[np.minimum(start + n, last)] - base
    runs: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (valid, before, weight), ascending
    if block is not None:
        valid = block[1] > 0
        before, w = span(np.where(valid, block[0], 0), np.where(valid, block[1], 0))
        runs.append((valid, before, w))
    if excluded is not None and excluded.size:
        for col in sorted_columns(np.where(excluded < 0, _BIG, excluded).astype(np.int64)):
            valid = col < _BIG
            before, w = span(np.where(valid, col, 0), 1)
            runs.append((valid, before, w))
    for valid, _, w in runs:
        total = total - np.where(valid, w, 0)
    target = np.minimum(np.floor(np.asarray(u) * total).astype(np.int64), total - 1)
    for valid, before, w in runs:
        target += np.where(valid & (target >= before), w, 0)
    pick = np.searchsorted(cum, base + np.maximum(target, 0), side="right") - 1 - start
    return np.where((total > 0) & (n > 0), pick, -1).astype(np.int64)


def nth_unused(u: np.ndarray, excluded: np.ndarray) -> np.ndarray:
    """The ``u``-th (0-based) integer that is not in its row of ``excluded``.

    ``excluded`` is (rows, k) of distinct non-negative values per row, −1 meaning "no value".
    Walking the excluded values in ascending order and stepping past each one that is ≤ the
    running answer maps a draw from the unused values back to the full range.
    """
    u = np.asarray(u, dtype=np.int64).copy()
    if excluded.size == 0:
        return u
    for column in sorted_columns(np.where(excluded < 0, _BIG, excluded).astype(np.int64)):
        u += u >= column
    return u


# Rows of excluded values are short (2–6 in the draws): an odd-even transposition network over the
# columns sorts 100k of them in 0.3–2.8 ms, where ``np.sort(axis=1)`` takes ~4 ms whatever the width.
NETWORK_MAX_WIDTH = 6


def sorted_columns(values: np.ndarray) -> np.ndarray:
    """Each row of ``values`` (rows, k) sorted ascending, returned as its k columns: (k, rows)."""
    if values.shape[1] > NETWORK_MAX_WIDTH:
        return np.ascontiguousarray(np.sort(values, axis=1).T)
    cols = np.ascontiguousarray(values.T)
    k = cols.shape[0]
    for sweep in range(k):  # k sweeps of compare-and-swap on alternate neighbours sort k values
        for i in range(sweep % 2, k - 1, 2):
            low = np.minimum(cols[i], cols[i + 1])
            np.maximum(cols[i], cols[i + 1], out=cols[i + 1])
            cols[i] = low
    return cols


def group_visits(group: np.ndarray, order: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(perm, visit): the rows sorted by (group, order), and each sorted row's visit number in its group.

    ``visit[k]`` is 0 for the first row of a group, 1 for the next, ...: the row ``perm[k]`` is its group's
    ``visit[k]``-th, and the row visited before it in its group is ``perm[k - 1]`` (when ``visit[k] > 0``).
    """
    perm = np.lexsort((order, group))
    g = group[perm]
    starts = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
    return perm, np.arange(len(g)) - np.repeat(starts, np.diff(np.r_[starts, len(g)]))


def draw_without_repeats(
    group: np.ndarray, order: np.ndarray, n: np.ndarray, streams: np.ndarray, draw: int
) -> np.ndarray:
    """Per row an index in [0, n), with no repeat inside a group while unused values remain.

    Rows of one ``group`` (e.g. one trajectory and category) are visited in ``order`` (the step);
    the j-th visit draws uniformly among the values the current cycle has not used yet, and a new
    cycle starts once all ``n`` are used — reuse instead of a crash on an exhausted list.
    Rows with n = 0 get −1.
    """
    rows = len(group)
    picks = np.full(rows, -1, dtype=np.int64)
    if rows == 0:
        return picks
    perm, occ = group_visits(group, order)
    n_sorted = np.asarray(n, dtype=np.int64)[perm]
    picked_sorted = np.full(rows, -1, dtype=np.int64)
    for j in range(int(occ.max()) + 1):
        at = np.flatnonzero((occ == j) & (n_sorted > 0))
        if at.size == 0:
            continue
        nj = n_sorted[at]
        used = j % nj  # values already used in the current cycle
        prior = np.full((at.size, j), -1, dtype=np.int64)
        for t in range(j):
            prior[:, t] = np.where(t < used, picked_sorted[at - 1 - t], -1)
        u = randint(streams[perm[at]], draw, nj - used)
        picked_sorted[at] = nth_unused(u, prior)
    picks[perm] = picked_sorted
    return picks


def draw_distinct(
    streams: np.ndarray,
    first_draw: int,
    n: np.ndarray,
    k: np.ndarray,
    excluded: np.ndarray | None = None,
    width: int | None = None,
) -> np.ndarray:
    """Per row ``k`` distinct indices in [0, n) avoiding ``excluded``; (rows, width), −1 padded.

    ``k`` must not exceed n minus the row's excluded values; draw ``first_draw + i`` picks the i-th.
    """
    rows = len(n)
    k = np.asarray(k, dtype=np.int64)
    width = int(k.max(initial=0)) if width is None else width
    ex = np.zeros((rows, 0), dtype=np.int64) if excluded is None else np.asarray(excluded, dtype=np.int64)
    n_ex = (ex >= 0).sum(axis=1)
    out = np.full((rows, width), -1, dtype=np.int64)
    for i in range(width):
        active = k > i
        if not active.any():
            break
        avail = np.asarray(n, dtype=np.int64) - n_ex - i
        u = randint(streams, first_draw + i, avail)
        pick = nth_unused(u, np.concatenate([ex, out[:, :i]], axis=1))
        out[:, i] = np.where(active, pick, -1)
    return out
