"""Resolved trajectories on disk between the reading pass and the shard stage (Arrow IPC files).

The reading pass appends each resolved chunk, in file order, to one spill file. Shards are blocks of
the trajectories *sorted by id*; when the file was already in that order (``syfis paths`` output,
PREVALENT) a shard reads its rows of the spill directly, otherwise the spill is scattered once into
one bucket file per shard, which the shard sorts on its own. Either way a process holds at most one
shard's trajectories (by default 50k) at a time, however long the input is.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.ipc as ipc

from syfis.builder.trajectories import Trajectories

SPILL_SCHEMA = pa.schema(
    [
        ("traj_id", pa.string()),
        ("number", pa.int64()),  # Trajectories.int_ids
        ("heading", pa.float64()),
        ("path", pa.list_(pa.int32())),  # running viewpoint ids (GraphCatalog.running)
        ("edges", pa.list_(pa.int32())),  # running edge ids, −1 at the last viewpoint
        ("instructions", pa.list_(pa.string())),
    ]
)
BUCKET_SCHEMA = SPILL_SCHEMA.append(pa.field("rank", pa.int64()))


def _arrow(values: list | pa.Array, type_: pa.DataType) -> pa.Array:
    return values if isinstance(values, pa.Array) else pa.array(values, type_)


def _batch(trajs: Trajectories) -> pa.RecordBatch:
    offsets = pa.array(trajs.path_offsets.astype(np.int32))
    numbers = trajs.int_ids if trajs.int_ids is not None else np.full(len(trajs), -1, dtype=np.int64)
    return pa.RecordBatch.from_arrays(
        [
            _arrow(trajs.traj_id, pa.string()),
            pa.array(numbers, pa.int64()),
            pa.array(trajs.heading, pa.float64()),
            pa.ListArray.from_arrays(offsets, pa.array(trajs.path.astype(np.int32))),
            pa.ListArray.from_arrays(offsets, pa.array(trajs.edges.astype(np.int32))),
            _arrow(trajs.instructions, pa.list_(pa.string())),
        ],
        schema=SPILL_SCHEMA,
    )


class SpillWriter:
    """Appends resolved chunks to ``path``; :meth:`close` gives the :class:`Spill`."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._writer = ipc.new_file(str(path), SPILL_SCHEMA)
        self._starts = [0]

    def write(self, trajs: Trajectories) -> None:
        if len(trajs):
            self._writer.write_batch(_batch(trajs))
            self._starts.append(self._starts[-1] + len(trajs))

    def close(self) -> Spill:
        self._writer.close()
        return Spill(self.path, np.array(self._starts, dtype=np.int64))


class Spill:
    """The spill file and the first row of each of its batches (``starts[-1]`` = all rows)."""

    def __init__(self, path: Path, starts: np.ndarray) -> None:
        self.path = path
        self.starts = starts

    def __len__(self) -> int:
        return int(self.starts[-1])

    def rows(self, lo: int, hi: int) -> pa.Table:
        """Rows [lo, hi) in spill order (reads only the batches they lie in)."""
        first = int(np.searchsorted(self.starts, lo, side="right")) - 1
        parts = []
        with pa.OSFile(str(self.path)) as f:
            reader = ipc.open_file(f)
            b = first
            while b < reader.num_record_batches and self.starts[b] < hi:
                batch = reader.get_batch(b)
                a = max(lo, int(self.starts[b])) - int(self.starts[b])
                z = min(hi, int(self.starts[b + 1])) - int(self.starts[b])
                parts.append(batch.slice(a, z - a))
                b += 1
        return pa.Table.from_batches(parts, schema=SPILL_SCHEMA)

    def batches(self) -> Iterator[tuple[int, pa.RecordBatch]]:
        with pa.OSFile(str(self.path)) as f:
            reader = ipc.open_file(f)
            for b in range(reader.num_record_batches):
                yield int(self.starts[b]), reader.get_batch(b)


class ShardSource:
    """The trajectories of shard i — ranks [lo, hi) of the id order — as tables in rank order.

    ``rank`` is None when the spill is already in id order; otherwise ``rank[k]`` is the position
    of spill row k in the id order and the rows are scattered into one bucket per shard.
    """

    def __init__(self, spill: Spill, bounds: np.ndarray, rank: np.ndarray | None, folder: Path,
                 shards: list[int]) -> None:
        self.spill = spill
        self.bounds = bounds  # shard i = ranks [bounds[i], bounds[i + 1])
        self.buckets: dict[int, Path] = {}
        if rank is not None:
            self._scatter(rank, folder, shards)

    def _scatter(self, rank: np.ndarray, folder: Path, shards: list[int]) -> None:
        writers = {}
        wanted = np.zeros(len(self.bounds) - 1, dtype=bool)
        wanted[shards] = True
        try:
            for i in shards:
                self.buckets[i] = folder / f"bucket-{i:05d}.arrow"
                writers[i] = ipc.new_file(str(self.buckets[i]), BUCKET_SCHEMA)
            for start, batch in self.spill.batches():
                r = rank[start : start + batch.num_rows]
                shard = np.searchsorted(self.bounds, r, side="right") - 1
                for i in np.unique(shard[wanted[shard]]).tolist():
                    rows = np.flatnonzero(shard == i)
                    part = batch.take(pa.array(rows))
                    writers[i].write_batch(
                        pa.RecordBatch.from_arrays([*part.columns, pa.array(r[rows])], schema=BUCKET_SCHEMA)
                    )
        finally:
            for w in writers.values():
                w.close()

    def table(self, i: int) -> pa.Table:
        """Shard i's trajectories in rank order."""
        lo, hi = int(self.bounds[i]), int(self.bounds[i + 1])
        if i not in self.buckets:
            return self.spill.rows(lo, hi)
        with pa.OSFile(str(self.buckets[i])) as f:
            table = ipc.open_file(f).read_all()
        table = table.take(pc.sort_indices(table.column("rank")))
        return table.drop_columns(["rank"])


def to_trajectories(table: pa.Table, vp_map: np.ndarray, edge_map: np.ndarray) -> Trajectories:
    """Spill rows as :class:`Trajectories` in the final numbering (``GraphCatalog.final``)."""
    path = table.column("path")
    lengths = pc.list_value_length(path).to_numpy(zero_copy_only=False).astype(np.int64)
    offsets = np.zeros(len(lengths) + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    flat = pc.list_flatten(path).to_numpy(zero_copy_only=False)
    edges = pc.list_flatten(table.column("edges")).to_numpy(zero_copy_only=False)
    n = table.num_rows
    return Trajectories(
        "",
        table.column("traj_id").combine_chunks(),  # ids and instructions only go on to the columns
        # Scans are not kept in the spill: every viewpoint id knows its scan (GraphIndex.vp_scan).
        np.full(n, -1, dtype=np.int32),
        [],
        table.column("heading").to_numpy(),
        offsets,
        vp_map[flat],
        table.column("instructions").combine_chunks(),
        edges=edge_map[edges],
        int_ids=table.column("number").to_numpy(),
    )
