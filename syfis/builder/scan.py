"""Stage 1 of a build, streaming: read → resolve against the graphs → steps, one chunk at a time.

Each chunk of the trajectory file is resolved (scans loaded as they are met, numbered in first-seen
order: the *running* numbering), its distinct step keys are marked and its kept trajectories are
appended to a spill file. What stays in memory per trajectory is its id (for repeats and the id order).
:func:`final_numbering` maps the running ids to the sorted-scan numbering the rows are built with.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from syfis.builder.ids import SeenIds, natural_order
from syfis.builder.reports import Reports
from syfis.builder.resolve import resolve_chunk
from syfis.builder.spill import Spill, SpillWriter
from syfis.builder.steps import expand
from syfis.builder.trajectories import LayoutChanged, Trajectories, read_chunks
from syfis.builder.world import GraphCatalog, GraphIndex
from syfis.counts import Counts
from syfis.errors import DataError, SyfisError
from syfis.world.geometry import NUM_VIEWS


@dataclass
class Scanned:
    """The trajectory file after one streaming pass.

    The kept trajectories are in ``spill`` (file order, running ids of ``catalog``); ``rank[k]`` is
    the position of spill row k in id order (None: already in id order). The distinct step keys
    are in the running numbering, see :func:`final_numbering`.
    """

    records: int
    skipped: Counts
    catalog: GraphCatalog
    set_keys: np.ndarray
    move_keys: np.ndarray
    spill: Spill
    rank: np.ndarray | None

    @property
    def trajectories(self) -> int:
        return len(self.spill)


class _KeyMarks:
    """Distinct keys as marks over the dense key spaces (np.unique over 7 M steps costs seconds)."""

    def __init__(self) -> None:
        self.sets = np.zeros(0, dtype=bool)
        self.moves = np.zeros(1, dtype=bool)  # slot 0 = STOP (move key −1)

    def mark(self, steps, index: GraphIndex) -> None:
        need_sets = index.num_vps * NUM_VIEWS
        need_moves = max(1, len(index.edge_src)) * NUM_VIEWS * 2 + 1
        if len(self.sets) < need_sets:
            self.sets = np.concatenate([self.sets, np.zeros(need_sets - len(self.sets), dtype=bool)])
        if len(self.moves) < need_moves:
            self.moves = np.concatenate([self.moves, np.zeros(need_moves - len(self.moves), dtype=bool)])
        self.sets[steps.set_key] = True
        self.moves[steps.move_key + 1] = True


class _IdOrder:
    """The ids of the kept trajectories, to sort them: 8 bytes each while every id is plain."""

    def __init__(self) -> None:
        self.numbers: list[np.ndarray] = []
        self.texts: dict[int, str] = {}  # kept position -> id, for ids that are not plain
        self.count = 0

    def add(self, trajs: Trajectories) -> None:
        numbers = trajs.int_ids
        for k in np.flatnonzero(numbers < 0).tolist():
            self.texts[self.count + k] = trajs.id_at(k)
        self.numbers.append(numbers)
        self.count += len(trajs)

    def rank(self) -> np.ndarray | None:
        """Position of each kept trajectory in id order; None when they are in that order already."""
        numbers = np.concatenate(self.numbers) if self.numbers else np.zeros(0, dtype=np.int64)
        if not self.texts:
            order = np.argsort(numbers, kind="stable")
        else:  # plain ids are their decimal text
            order = natural_order([self.texts.get(k) or str(v) for k, v in enumerate(numbers.tolist())])
        if (order == np.arange(len(order))).all():
            return None
        rank = np.empty(len(order), dtype=np.int64)
        rank[order] = np.arange(len(order), dtype=np.int64)
        return rank


def scan_trajectories(path: Path, connectivity_dir: Path, spill_dir: Path, reports: Reports,
                      threads: int = 1) -> Scanned:
    """Read, resolve and expand the trajectory file chunk by chunk (one pass; see :class:`Scanned`).

    ``threads`` blocks of a line-per-record file are parsed at a time while this thread resolves the
    chunk before them (:func:`.trajectories.read_chunks`).
    """
    from syfis.world.graph import GraphStore

    store = GraphStore(connectivity_dir)
    try:
        return _scan(path, store, spill_dir, reports, fast=True, threads=threads)
    except LayoutChanged:  # a line-per-record file with an odd record late on: the precise reader
        for name in ("read_trajectories", "resolve_against_graphs", "steps"):
            reports.stages.pop(name, None)
        return _scan(path, store, spill_dir, reports, fast=False)


def _scan(path: Path, store, spill_dir: Path, reports: Reports, fast: bool, threads: int = 1) -> Scanned:
    catalog, seen, skipped = GraphCatalog(store), SeenIds(), Counts()
    marks, ids = _KeyMarks(), _IdOrder()
    writer = SpillWriter(spill_dir / "trajectories.arrow")
    records = steps = 0
    chunks = read_chunks(path, fast=fast, threads=threads)
    try:
        while True:
            with reports.timed("read_trajectories"):
                raw = next(chunks, None)
            if raw is None:
                break
            records += len(raw)
            with reports.timed("resolve_against_graphs"):
                kept = resolve_chunk(raw, catalog, seen, skipped)
                del raw
            with reports.timed("steps"):
                chunk_steps = expand(kept, catalog.running())
                marks.mark(chunk_steps, catalog.running())
                steps += len(chunk_steps)
                del chunk_steps
                ids.add(kept)
                writer.write(kept)
    finally:
        spill = writer.close()
    r = reports["read_trajectories"]
    r.inputs = r.outputs = records
    if records == 0:
        raise DataError(path, "", "the trajectory file holds no trajectories")
    r = reports["resolve_against_graphs"]
    r.inputs, r.outputs = records, len(spill)
    r.count(skipped)
    if len(spill) == 0:
        raise SyfisError(
            f"no trajectory of {path} fits the graphs: "
            + ", ".join(f"{k}: {v}" for k, v in skipped.sorted_counts().items())
        )
    with reports.timed("steps") as r:
        r.inputs, r.outputs = len(spill), steps
        set_keys = np.flatnonzero(marks.sets)
        move_keys = np.flatnonzero(marks.moves) - 1
        rank = ids.rank()
    return Scanned(records, skipped, catalog, set_keys, move_keys, spill, rank)


@dataclass(frozen=True)
class Numbering:
    """The final graph index (sorted scans) and the maps from the reading pass's running ids."""

    index: GraphIndex
    vp_map: np.ndarray
    edge_map: np.ndarray  # one extra last entry −1

    def set_keys(self, running: np.ndarray) -> np.ndarray:
        g, t = np.divmod(running, NUM_VIEWS)
        return np.sort(self.vp_map[g].astype(np.int64) * NUM_VIEWS + t)

    def move_keys(self, running: np.ndarray) -> np.ndarray:
        """(edge, agent view, arrives) keys in the final numbering; −1 (STOP) stays."""
        stop = running < 0
        rest, arrives = np.divmod(np.maximum(running, 0), 2)
        edge, view = np.divmod(rest, NUM_VIEWS)
        final = (self.edge_map[edge].astype(np.int64) * NUM_VIEWS + view) * 2 + arrives
        return np.sort(np.where(stop, -1, final))


def final_numbering(scanned: Scanned) -> Numbering:
    return Numbering(*scanned.catalog.final())
