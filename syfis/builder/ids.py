"""Trajectory ids: which are plain decimal numbers, their sort order, and which repeat.

R2R, PREVALENT and ``syfis paths`` number their paths with plain decimal integers; such ids are kept
as int64 (8 bytes, sorted and compared at numpy speed) and their text is only needed for output.
Any other id is compared as text.
"""

from __future__ import annotations

import numpy as np


def plain_numbers(traj_ids: list[str]) -> np.ndarray:
    """Per id its value when it is a plain decimal integer (as :func:`numeric_ids` accepts), else −1."""
    if not traj_ids:
        return np.zeros(0, dtype=np.int64)
    ids = np.array(traj_ids, dtype=np.str_)
    lengths = np.char.str_len(ids)
    plain = np.char.isdigit(ids) & (lengths <= 18) & ((lengths == 1) | ~np.char.startswith(ids, "0"))
    out = np.full(len(traj_ids), -1, dtype=np.int64)
    out[plain] = ids[plain].astype(np.int64)
    return out


def numeric_ids(traj_ids: list[str]) -> np.ndarray | None:
    """The ids as int64 when every one is a plain decimal integer (no sign, no leading zero), else None."""
    if not traj_ids:
        return np.zeros(0, dtype=np.int64)
    ids = np.array(traj_ids, dtype=np.str_)
    lengths = np.char.str_len(ids)
    plain = np.char.isdigit(ids) & (lengths <= 18) & ((lengths == 1) | ~np.char.startswith(ids, "0"))
    return ids.astype(np.int64) if plain.all() else None


def natural_order(traj_ids: list[str]) -> np.ndarray:
    """Sort order of trajectory ids: numeric ids by value, then the others as strings."""
    ints = numeric_ids(traj_ids)
    if ints is not None:
        return np.argsort(ints, kind="stable")
    return np.array(
        sorted(
            range(len(traj_ids)),
            key=lambda i: (0, int(traj_ids[i]), "") if traj_ids[i].isdigit() else (1, 0, traj_ids[i]),
        ),
        dtype=np.int64,
    )


class SeenIds:
    """The trajectory ids met so far, to skip repeats (the first record with an id is kept).

    Plain decimal ids are kept as sorted int64 runs merged like a log-structured tree (8 bytes per
    id, amortised O(log n) per lookup); other ids (rare: R2R-format files use integers) as a set.
    For plain ids, equal values mean equal text, so this is equality of the ids as text.
    """

    def __init__(self) -> None:
        self.runs: list[np.ndarray] = []
        self.texts: set[str] = set()
        self.largest = -1  # of the plain ids met so far: a chunk of larger ids needs no lookup

    def repeated(self, traj_ids: list[str], numbers: np.ndarray) -> np.ndarray:
        """Per id (in file order) whether it was met before, earlier in this call included; records them.

        ``traj_ids`` is only read where ``numbers`` is −1 (an id that is not a plain number).
        """
        dup = np.zeros(len(numbers), dtype=bool)
        at = np.flatnonzero(numbers >= 0)
        values = numbers[at]
        order = np.argsort(values, kind="stable")
        ranked = values[order]
        seen = np.zeros(len(values), dtype=bool)
        seen[order[1:]] = ranked[1:] == ranked[:-1]
        if len(values) and ranked[0] <= self.largest:
            for run in self.runs:
                pos = np.minimum(np.searchsorted(run, values), len(run) - 1)
                seen |= run[pos] == values
        dup[at] = seen
        new = np.sort(values[~seen])  # distinct: repeats inside the chunk are marked seen
        if len(new):
            self.largest = max(self.largest, int(new[-1]))
            self.runs.append(new)
            while len(self.runs) > 1 and len(self.runs[-2]) <= 2 * len(self.runs[-1]):
                last = self.runs.pop()  # runs hold disjoint ids: merging is a sort of two sorted runs
                self.runs[-1] = np.sort(np.concatenate([self.runs[-1], last]), kind="stable")
        for i in np.flatnonzero(numbers < 0).tolist():
            t = traj_ids[i]
            if t in self.texts:
                dup[i] = True
            else:
                self.texts.add(t)
        return dup
