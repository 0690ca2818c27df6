"""Augmentation trajectories sampled from the graphs (docs/design.md §6): shortest paths between random
viewpoint pairs with 4–7 moves, on the train scans only, written as an R2R-format file.

Pairs are drawn uniformly (with replacement) from all valid (start, goal) pairs of all scans, so big
houses contribute more; the start heading is uniform in [0, 2π). Records carry ``"instructions": []``
(there is no instruction yet: SyFiS supplies the sub-instructions), ``distance`` in metres and an
integer ``path_id`` 0…N−1. The same data, seed and N give the same file.
"""

from __future__ import annotations

import json
import math
import os
import uuid
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np

from syfis.errors import DataError, SyfisError
from syfis.io.jsonio import read_json
from syfis.runtime.determinism import stable_seed
from syfis.world.graph import GraphStore, NavGraph

MIN_MOVES = 4
MAX_MOVES = 7


def train_scans(data) -> list[str]:
    """Scans of the train split: ``r2r/split_scans.json`` when present, else the scans of R2R_train."""
    split_file = data.root / "r2r" / "split_scans.json"
    if split_file.is_file():
        listing = read_json(split_file)
        if not isinstance(listing, dict) or not isinstance(listing.get("train"), list):
            raise DataError(split_file, "", "expected an object with a 'train' list of scans")
        return sorted(set(listing["train"]))
    r2r = data.r2r_file("train")
    records = read_json(r2r)
    if not isinstance(records, list):
        raise DataError(r2r, "", "expected a JSON list of episodes")
    return sorted(
        {rec["scan"] for rec in records if isinstance(rec, dict) and isinstance(rec.get("scan"), str)}
    )


def move_counts(graph: NavGraph) -> np.ndarray:
    """Number of moves of the shortest path between every pair of nodes (−1 when unreachable)."""
    dist, nxt = graph._all_pairs
    n = len(graph.ids)
    target = np.broadcast_to(np.arange(n), (n, n))
    pos = np.broadcast_to(np.arange(n)[:, None], (n, n)).copy()
    hops = np.where(np.isfinite(dist), -1, -2)
    hops[pos == target] = 0
    for k in range(1, n):
        todo = hops == -1
        if not todo.any():
            break
        pos = np.where(todo, nxt[pos, target], pos)
        hops[todo & (pos == target)] = k
    return np.where(hops == -2, -1, hops)


def valid_pairs(graph: NavGraph, min_moves: int, max_moves: int) -> np.ndarray:
    """(start, goal) node indices of included viewpoints whose shortest path has min…max moves."""
    hops = move_counts(graph)
    included = np.array([vp in graph for vp in graph.ids])
    ok = (hops >= min_moves) & (hops <= max_moves) & included[:, None] & included[None, :]
    return np.argwhere(ok)


def check_counts(num: int, min_moves: int = MIN_MOVES, max_moves: int = MAX_MOVES) -> None:
    """The numbers ``sample_paths`` takes, checked before any work (the CLI calls it first)."""
    if num < 1:
        raise SyfisError(f"--num must be at least 1, got {num}")
    if not 1 <= min_moves <= max_moves:
        raise SyfisError(f"need 1 ≤ min moves ≤ max moves, got {min_moves}…{max_moves}")


def sample_paths(
    store: GraphStore,
    scans: list[str],
    num: int,
    seed: int = 0,
    min_moves: int = MIN_MOVES,
    max_moves: int = MAX_MOVES,
    on_scan: Callable[[], None] | None = None,
) -> Iterator[dict]:
    """``num`` R2R-format records of shortest paths between random viewpoint pairs on ``scans``.

    The graphs and the draws are prepared here (errors are raised now); the records are made one at
    a time as the iterator is consumed, so ``write_r2r`` streams millions of them in flat memory.
    """
    check_counts(num, min_moves, max_moves)
    graphs, pairs = [], []
    for scan in sorted(scans):
        graph = store[scan]
        graphs.append(graph)
        pairs.append(valid_pairs(graph, min_moves, max_moves))
        if on_scan is not None:
            on_scan()
    sizes = np.array([len(p) for p in pairs], dtype=np.int64)
    if sizes.sum() == 0:
        raise SyfisError(
            f"no viewpoint pair on the {len(scans)} scans has a shortest path of "
            f"{min_moves}–{max_moves} moves"
        )
    rng = np.random.default_rng(stable_seed(seed, "syfis paths", min_moves, max_moves))
    picks = rng.integers(0, int(sizes.sum()), size=num)
    headings = rng.uniform(0.0, 2 * math.pi, size=num)
    bounds = np.cumsum(sizes)
    scan_of = np.searchsorted(bounds, picks, side="right")
    local = picks - (bounds - sizes)[scan_of]
    return _records(graphs, pairs, scan_of, local, headings)


def _records(graphs: list[NavGraph], pairs: list[np.ndarray], scan_of: np.ndarray, local: np.ndarray,
             headings: np.ndarray) -> Iterator[dict]:
    for k in range(len(headings)):
        graph = graphs[scan_of[k]]
        a, b = pairs[scan_of[k]][local[k]]
        dist, nxt = graph._all_pairs
        path = [int(a)]
        while path[-1] != b:
            path.append(int(nxt[path[-1], b]))
        yield {
            "distance": round(float(dist[a, b]), 4),
            "scan": graph.scan,
            "path_id": k,
            "path": [graph.ids[i] for i in path],
            "heading": round(float(headings[k]), 6),
            "instructions": [],
        }


def write_r2r(records: Iterable[dict], path: str | Path) -> tuple[int, int]:
    """An R2R-format JSON list, one record per line, written to a temporary name and renamed.

    Records are written as they come (an iterator is never held whole); returns (records, steps).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    count = steps = 0
    try:
        with tmp.open("w", encoding="utf-8") as f:
            f.write("[\n")
            for rec in records:
                f.write(",\n" if count else "")
                f.write(json.dumps(rec, separators=(",", ":")))
                count += 1
                steps += len(rec.get("path", ()))
            f.write("\n]\n" if count else "]\n")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return count, steps
