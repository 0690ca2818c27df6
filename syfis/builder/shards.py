"""Stage 4 of a build: assembly and writing, shard by shard, chunk by chunk (one row group each).

A shard is written under this process's temporary name (``.{name}.{pid}.tmp``), its completion
record is written, then it is renamed (see :mod:`syfis.builder.output`). Shards run in this process or
in forked workers (:mod:`.executor`). A full disk removes the shard's temporary and raises
:class:`DiskFull`, which carries what the finished chunks took so the build can estimate the rest.
"""

from __future__ import annotations

import os
import time
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from syfis.builder import assembly, draws
from syfis.builder.columns import WRITE_SCHEMA, WRITE_SCHEMA_WITH_TIER, Dictionaries, Template, chunk_table
from syfis.builder.executor import Executor
from syfis.builder.keytables import Categories, SetTables
from syfis.builder.output import OutputDir, is_disk_full
from syfis.builder.scan import Numbering
from syfis.builder.spill import ShardSource, to_trajectories
from syfis.builder.steps import expand
from syfis.builder.trajectories import Trajectories
from syfis.dataset import SCHEMA_VERSION, ShardCounts, write_json_atomic
from syfis.errors import SyfisError
from syfis.io.hashing import sha256_file

# Columns whose values repeat (ids, labels, phrases, phrase+landmark texts) are dictionary-encoded;
# they reach the writer as dictionary arrays (columns.WRITE_SCHEMA), so it stores our codes as they are.
DICTIONARY_COLUMNS = [
    "split",
    "scan",
    "path_id",
    "traj_id",
    "viewpoint",
    "next_viewpoint",
    "category",
    "verb",
    "landmark",
    "positive",
    "anchor",
    "negatives.list.element.text",
    "negatives.list.element.landmark",
    "negatives.list.element.kind",
    "distinctive.list.element",
    "hard.list.element",
    "easy.list.element",
    "target_labels.list.element",
    "candidates.list.element",
    "instructions.list.element",
    "tier",
]
STATISTICS_COLUMNS = [
    "split",
    "scan",
    "path_id",
    "traj_id",
    "step",
    "num_steps",
    "category",
    "fallback",
    "num_negatives",
]


def shard_bounds(n: int, num_shards: int, i: int) -> tuple[int, int]:
    """Trajectories [lo, hi) of shard i: contiguous blocks of the sorted trajectories."""
    return i * n // num_shards, (i + 1) * n // num_shards


# Trajectories per chunk (one row group): 32k (≈ 210k steps) costs 15 % less CPU per row than 16k — the
# per-chunk work of columns, dictionaries and pages is spread over more rows — and 64k no less again.
CHUNK_TRAJECTORIES = 32_768


@dataclass(frozen=True)
class ShardWork:
    """Everything a shard needs (read-only; forked workers share it): the task of the executor.

    The build's pipeline (:mod:`.pipeline`) makes it; it lives here, with the code that consumes it.
    """

    split: str
    seed: int
    negatives: int
    hard_negatives: int
    out: OutputDir
    num_shards: int
    fingerprint: str
    numbering: Numbering
    categories: Categories
    sets: SetTables
    dicts: Dictionaries
    template: Template
    source: ShardSource | None = None

    def bounds(self, i: int) -> tuple[int, int]:
        return int(self.source.bounds[i]), int(self.source.bounds[i + 1])

    def __call__(self, i: int) -> dict:
        return build_shard(self, i)


def assemble_chunk(work: ShardWork, trajs: Trajectories, stats: ShardCounts):
    """The table of the trajectories ``trajs`` (final numbering, id order), updating ``stats``."""
    index = work.numbering.index
    steps = expand(trajs, index)
    category = work.categories.of(steps.move_key)
    sets, phrases = work.sets, work.categories.phrases
    key_rows = sets.key_rows(steps)
    chosen = sets.selection
    if chosen is not None:  # stairs say which way: UP or DOWN whatever the motion rule made of the move
        forced = chosen.category[key_rows]
        category = np.where(forced >= 0, forced, category)
    code = sets.reason_code[key_rows]
    code = np.where((code == 0) & (phrases.count[category] == 0), len(sets.reason_names) - 1, code)
    keep = np.flatnonzero(code == 0)
    dropped = stats.dropped_steps
    for c, count in enumerate(np.bincount(code, minlength=len(sets.reason_names)).tolist()):
        if c and count:
            dropped[sets.reason_names[c]] = dropped.get(sets.reason_names[c], 0) + count
    # Draws only for the rows that are written: "no repeated phrase in a trajectory" is about its rows.
    numbers = trajs.numbers()  # the ids' text is only needed when some id is not a plain number
    traj_keys = draws.trajectory_keys(work.seed, work.split, trajs.ids() if numbers is None else [], numbers)
    streams = draws.step_streams(traj_keys[steps.traj[keep]], steps.step[keep])
    kr = key_rows[keep]
    k = sets.keyed
    negatives = assembly.draw_negative_landmarks(
        streams,
        k.hard_flat,
        k.hard_start[kr],
        k.hard_size[kr],
        k.easy_flat,
        k.easy_start[kr],
        k.easy_size[kr],
        work.negatives,
        work.hard_negatives,
    )
    # Each phrase is drawn among those whose spatial word fits its landmark: the negatives' come after them.
    kept_verbs = assembly.draw_verbs(
        phrases, category[keep], steps.traj[keep], steps.step[keep], streams, work.negatives,
        work.dicts.fit, k.positive[kr], negatives.labels,
    )
    kept = steps.take(keep)
    table = chunk_table(
        work.split, trajs, kept, index, k, kr, category[keep], kept_verbs, negatives, work.dicts,
        work.template, None if chosen is None else chosen.tier[kr],
    )
    stats.steps += len(steps)
    stats.rows += len(keep)
    stats.trajectories += len(trajs)
    stats.trajectories_with_rows += int(len(kept) and 1 + np.count_nonzero(np.diff(kept.traj)))
    stats.fallback += int(k.fallback[kr].sum())
    if chosen is not None:
        _count_tiers(stats, chosen, kr)
    stats.anchor_missing += int((kept_verbs.anchor < 0).sum())
    stats.phrase_fallback += kept_verbs.fallbacks()
    stats.hard_negatives += int(negatives.hard.sum())
    stats.easy_negatives += int((negatives.labels >= 0).sum() - negatives.hard.sum())
    cats = stats.categories
    for c, count in enumerate(np.bincount(category[keep], minlength=len(phrases.categories)).tolist()):
        if count:
            cats[phrases.categories[c]] = cats.get(phrases.categories[c], 0) + count
    by_k = stats.rows_by_num_negatives
    for c, count in enumerate(np.bincount(negatives.count, minlength=work.negatives + 1).tolist()):
        if count:
            by_k[str(c)] = by_k.get(str(c), 0) + count
    return table


def _count_tiers(stats: ShardCounts, chosen, kr: np.ndarray) -> None:
    """Rows per landmark tier and motion-only rows per reason (docs/build.md "Landmark tiers")."""
    from syfis.builder.selection import MOTION_REASONS, TIERS

    for c, count in enumerate(np.bincount(chosen.tier[kr], minlength=len(TIERS)).tolist()):
        if count:
            stats.tiers[TIERS[c]] = stats.tiers.get(TIERS[c], 0) + count
    reasons = chosen.motion_reason[kr]
    for c, count in enumerate(np.bincount(reasons, minlength=len(MOTION_REASONS)).tolist()):
        if c and count:
            name = MOTION_REASONS[c]
            stats.motion_only_reasons[name] = stats.motion_only_reasons.get(name, 0) + count


def shard_chunks(work: ShardWork, i: int):
    """Shard i's trajectories, :data:`CHUNK_TRAJECTORIES` at a time, in id order (final numbering)."""
    lo, hi = work.bounds(i)
    if i in work.source.buckets:  # the shard sorts its bucket (one shard's trajectories) first
        table = work.source.table(i)
        for start in range(0, hi - lo, CHUNK_TRAJECTORIES):
            part = table.slice(start, CHUNK_TRAJECTORIES)
            yield to_trajectories(part, work.numbering.vp_map, work.numbering.edge_map)
        return
    for start in range(lo, hi, CHUNK_TRAJECTORIES):
        part = work.source.spill.rows(start, min(hi, start + CHUNK_TRAJECTORIES))
        yield to_trajectories(part, work.numbering.vp_map, work.numbering.edge_map)


# zstd level 1 (Arrow's default) and 1 MiB pages: higher levels cost more CPU than they save in bytes.
PAGE_BYTES = 1 << 20


def open_writer(path: Path, fingerprint: str, with_tier: bool = False):
    """A Parquet writer for shards: dictionary arrays in, plain :data:`SCHEMA` types for readers.

    The Arrow schema is not stored (it would make readers return dictionary columns); Parquet's own
    logical types give back exactly :data:`SCHEMA`. Fingerprint and schema version go into the
    file's key-value metadata.
    """
    import pyarrow.parquet as pq

    writer = pq.ParquetWriter(
        path,
        WRITE_SCHEMA_WITH_TIER if with_tier else WRITE_SCHEMA,
        compression="zstd",
        compression_level=1,
        use_dictionary=DICTIONARY_COLUMNS,
        write_statistics=STATISTICS_COLUMNS,
        data_page_size=PAGE_BYTES,
        store_schema=False,
    )
    writer.add_key_value_metadata(
        {"syfis.fingerprint": fingerprint, "syfis.schema_version": SCHEMA_VERSION}
    )
    return writer


def write_chunk(writer, table) -> None:
    """One chunk = one row group, so each column chunk has exactly one dictionary (the chunk's)."""
    writer.write_table(table, row_group_size=max(1, table.num_rows))


class DiskFull(SyfisError):
    """The filesystem of OUT filled up while shard ``index`` was written; its temporary is removed.

    ``bytes_per_trajectory`` is what the shard's finished chunks took (0 when none finished), so the
    parent can say roughly how much space the rest of the build needs. The constructor's arguments
    are its ``args``, so it pickles back from a worker (:mod:`.executor`) whole.
    """

    def __init__(self, folder: str, index: int, bytes_per_trajectory: float) -> None:
        super().__init__(folder, index, bytes_per_trajectory)
        self.folder, self.index, self.bytes_per_trajectory = folder, index, bytes_per_trajectory

    def __str__(self) -> str:
        return f"no space left on the device of {self.folder} while writing shard {self.index}"


def build_shard(work: ShardWork, i: int, on_chunk=None) -> dict:
    """Write shard i (temp name → completion record → final name) and return its record."""
    split, n = work.split, work.num_shards
    tmp, record_path = work.out.temp_path(split, i, n), work.out.record_path(split, i, n)
    stats = ShardCounts()
    cpu = time.process_time()
    written = 0  # trajectories whose rows reached the file
    try:
        with open_writer(tmp, work.fingerprint, work.sets.selection is not None) as writer:
            for trajs in shard_chunks(work, i):
                write_chunk(writer, assemble_chunk(work, trajs, stats))
                written += len(trajs)
                if on_chunk is not None:
                    on_chunk(len(trajs))
        return _finish_shard(work, i, tmp, stats, cpu)
    except OSError as e:
        size = tmp.stat().st_size if tmp.is_file() else 0
        tmp.unlink(missing_ok=True)
        if not is_disk_full(e):
            raise
        record_path.unlink(missing_ok=True)  # the shard is not complete: its record must not say so
        raise DiskFull(str(work.out.root), i, size / written if written else 0.0) from None


def _finish_shard(work: ShardWork, i: int, tmp: Path, stats: ShardCounts, cpu: float) -> dict:
    split, n = work.split, work.num_shards
    lo, hi = work.bounds(i)
    final, record_path = work.out.shard_path(split, i, n), work.out.record_path(split, i, n)
    record = {
        "file": final.name,
        "index": i,
        "num_shards": n,
        "fingerprint": work.fingerprint,
        "rows": stats.rows,
        "bytes": tmp.stat().st_size,
        "sha256": sha256_file(tmp),
        "trajectories": [lo, hi],
        "counts": stats.to_dict(),
        "cpu_seconds": round(time.process_time() - cpu, 3),
    }
    write_json_atomic(record_path, record)
    os.replace(tmp, final)
    return record


def build_shards(work: ShardWork, todo: list[int], workers: int, progress_factory=None) -> list[dict]:
    """Build the shards ``todo``: in this process, or in ``workers`` forked ones (:class:`Executor`)."""
    total = sum(work.bounds(i)[1] - work.bounds(i)[0] for i in todo)
    show = progress_factory(f"build {work.split}", total) if progress_factory and todo else nullcontext()
    records = []
    if min(workers, len(todo)) <= 1:
        with show as advance:
            for i in todo:
                records.append(build_shard(work, i, on_chunk=advance))
        return records
    executor = Executor(work, todo, workers)  # forks before the progress display starts its thread
    with show as advance:
        for record in executor.results():
            records.append(record)
            if advance is not None:
                lo, hi = record["trajectories"]
                advance(hi - lo)
    return records
