"""`syfis build` as a pipeline of named stages, each with a typed result and a counted report.

    open_inputs (:mod:`.inputs`) → scan_trajectories (:mod:`.scan`: read → resolve against graphs →
    steps, chunk by chunk, spilled to disk) → categories → landmarks → landmark_sets
    (:mod:`.keytables`) → plan_shards → assemble_and_write (:mod:`.shards`, per shard) → the split's
    record (:mod:`.record`)

Reading streams: each chunk of the trajectory file is resolved, its distinct step keys marked and
its trajectories appended to a spill file, so no stage holds the whole file. Per-key work
(categories, landmark sets) runs once per distinct key; the last stage runs per shard — contiguous
blocks of the trajectories sorted by id — in ``--workers`` processes (:mod:`.executor`), chunk by
chunk. Because every random draw is keyed by (seed, split, traj_id, step) the rows do not depend on
workers, shards or chunking. This module only strings the stages together: :func:`prepare` runs
everything before the shards, :func:`run_build` the rest.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from syfis import __version__
from syfis.builder.columns import Dictionaries, Template
from syfis.builder.config import BuildConfig
from syfis.builder.inputs import Inputs, open_inputs, resolve_detector
from syfis.builder.keytables import (
    Categories,
    Landmarks,
    SetTables,
    categories_stage,
    landmark_sets_stage,
    landmarks_stage,
)
from syfis.builder.output import OutputDir, is_disk_full, tree_bytes
from syfis.builder.record import (
    disk_full_message,
    empty_build_message,
    full_before_shards_message,
    portable_config,
    portable_inputs,
    write_split,
)
from syfis.builder.reports import Reports
from syfis.builder.scan import Scanned, final_numbering, scan_trajectories
from syfis.builder.shards import DiskFull, ShardWork, build_shards, shard_bounds
from syfis.builder.spill import ShardSource
from syfis.dataset import SCHEMA_VERSION, ShardCounts, ShardRecord, SplitEntry
from syfis.errors import SyfisError
from syfis.io.hashing import sha256_file


def _digest(obj: object) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


# --- the plan of the shards and the build's fingerprint -------------------------------------


def fingerprint_of(config: BuildConfig, rule, num_shards: int, traj_sha256: str, connectivity: str,
                   categories: Categories, sets: SetTables, detector_id: dict) -> str:
    """A digest of what decides the rows — settings and input checksums, no paths — so a moved
    or copied output folder (or data dir) keeps its complete shards."""
    return _digest(
        {
            "schema": SCHEMA_VERSION,
            "syfis": __version__,
            "config": config.rows_config(),
            "num_shards": num_shards,
            "rule": asdict(rule),
            "connectivity": connectivity,
            "motion_phrases": categories.phrase_files,
            "landmark_lookups": sets.keyed.digest,
            "trajectories": traj_sha256,
            "detector": detector_id,
        }
    )


# --- the whole build ------------------------------------------------------------------------------


class EmptyBuild(SyfisError):
    """A build that produced no row at all: almost always a wrong input or option, never what one wants."""


@dataclass
class Prepared:
    """A build up to its shard stage: the resolved config, the work of the shards, what was read."""

    config: BuildConfig  # resolved: every default that depends on the inputs filled in
    work: ShardWork
    inputs: Inputs
    scanned: Scanned
    landmarks: Landmarks
    inputs_record: dict  # info.json "inputs"
    reports: Reports


def prepare(config: BuildConfig, spill_dir: Path, say=print, progress: bool = True) -> Prepared:
    """Every stage before the shards: inputs, the streaming pass, per-key tables, the plan."""
    from syfis.motion import MotionRule
    from syfis.motion.rules import DEFAULT_THETA_E_DEG, DEFAULT_THETA_H_DEG

    reports = Reports()
    out = OutputDir(config.out)
    template = Template.parse(config.template)
    config = replace(
        config,
        theta_h=DEFAULT_THETA_H_DEG if config.theta_h is None else config.theta_h,
        theta_e=DEFAULT_THETA_E_DEG if config.theta_e is None else config.theta_e,
    )
    rule = MotionRule(config.motion_rule, config.theta_h, config.theta_e)
    inputs = open_inputs(config, say)
    config = resolve_detector(config, inputs, out)
    # The input checksum (a few hundred MB at PREVALENT scale) is hashed in a thread while the
    # file is read: hashlib and file reads release the GIL. It is joined before any fork.
    with ThreadPoolExecutor(1) as hasher:
        file = inputs.trajectories
        traj_sha256 = hasher.submit(sha256_file, file) if file.is_file() else None
        scanned = scan_trajectories(file, inputs.data.connectivity_dir, spill_dir, reports, config.workers)
        traj_digest = traj_sha256.result() if traj_sha256 is not None else sha256_file(inputs.trajectories)
    numbering = final_numbering(scanned)
    index = numbering.index
    set_keys, move_keys = numbering.set_keys(scanned.set_keys), numbering.move_keys(scanned.move_keys)
    categories = categories_stage(config, rule, index, move_keys, reports)
    landmarks = landmarks_stage(config, index, set_keys, reports, say, progress)
    sets = landmark_sets_stage(config, index, set_keys, landmarks, reports, move_keys, categories.phrases)
    landmarks = replace(landmarks, table=None)  # every lookup is in ``sets`` now; forked workers need none
    dicts = Dictionaries(index, categories.phrases, sets.keyed.labels, sets.keyed)
    n = config.num_shards or max(1, math.ceil(scanned.trajectories / config.trajectories_per_shard))
    config = replace(
        config,
        num_shards=n,
        data_dir=str(inputs.data.root),
        trajectories=str(inputs.trajectories),
        out=str(out.root),
    )
    connectivity = {scan: sha256_file(scanned.catalog.store.path_of(scan)) for scan in index.scans}
    inputs_record = {
        "trajectories": {"file": str(inputs.trajectories), "sha256": traj_digest, "records": scanned.records},
        "connectivity": {"scans": len(connectivity), "sha256": _digest(connectivity)},
        "motion_phrases": categories.phrase_files,
        "landmark_table": {"file": str(landmarks.table_path), "lookups_sha256": sets.keyed.digest},
        "data_dir": str(inputs.data.root),
        "sample_world": inputs.sample_world,
    }
    fingerprint = fingerprint_of(config, rule, n, traj_digest, inputs_record["connectivity"]["sha256"],
                                 categories, sets, landmarks.detector_id)
    work = ShardWork(config.split, config.seed, config.negatives, config.hard_negatives, out, n, fingerprint,
                     numbering, categories, sets, dicts, template)
    return Prepared(config, work, inputs, scanned, landmarks, inputs_record, reports)


def plan_shards(p: Prepared, todo: list[int], spill_dir: Path) -> ShardWork:
    """The shard work with its source: bounds of each shard in id order, buckets when unsorted."""
    n, total = p.work.num_shards, p.scanned.trajectories
    bounds = np.array([shard_bounds(total, n, i)[0] for i in range(n)] + [total], dtype=np.int64)
    source = ShardSource(p.scanned.spill, bounds, p.scanned.rank, spill_dir, todo)
    return replace(p.work, source=source)


def run_build(config: BuildConfig, say=print, progress_factory=None, allow_empty: bool = False) -> dict:
    """Build (or resume) one split into ``config.out``; returns the split's entry of info.json.

    Holds the folder's build lock for the split (or the shard of ``--shard-index``) throughout;
    a build with no row at all raises :class:`EmptyBuild` (after writing info.json) unless
    ``allow_empty``. A build that fails before writing anything leaves no folder behind, and the
    spill is removed whatever happens.
    """
    out = OutputDir(config.out)
    try:
        return _run_build(config, out, say, progress_factory, allow_empty)
    except _FullBeforeShards as e:  # said after the cleanup, so that what it calls kept is what is left
        raise SyfisError(full_before_shards_message(out, config.split, e.error, e.spill_bytes)) from None


class _FullBeforeShards(Exception):
    """The disk filled outside the shard stage (the spill, the landmark table); ``spill_bytes``: what
    the temporary spill held then."""

    def __init__(self, error: OSError, spill_bytes: int) -> None:
        super().__init__(error, spill_bytes)
        self.error, self.spill_bytes = error, spill_bytes


def _run_build(config: BuildConfig, out: OutputDir, say, progress_factory, allow_empty: bool) -> dict:
    started = time.perf_counter()
    created = [d for d in (out.root, out.meta) if not d.exists()]
    try:
        with out.build_lock(config.split, config.shard_index):
            try:
                return _build_locked(config, out, started, say, progress_factory, allow_empty)
            except KeyboardInterrupt:  # Ctrl-C mid-shard: under the lock, the temporaries are ours
                _remove_interrupted(out, config.split, config.shard_index)
                raise
            finally:
                if out.meta in created:
                    out.drop_locks_if_unused()
    finally:
        for d in reversed(created):  # a build that failed before writing anything leaves no folder
            if d.is_dir() and not any(d.iterdir()):
                d.rmdir()


def _remove_interrupted(out: OutputDir, split: str, shard_index: int | None) -> None:
    """The temporary shards of ``split`` (or of its shard ``shard_index``) that an interrupted build
    leaves: only complete shards stay, as the interruption message says."""
    if not out.data.is_dir():
        return
    index = "[0-9]" * 5 if shard_index is None else f"{shard_index:05d}"
    for tmp in out.data.glob(f".{split}-{index}-of-*.tmp"):
        tmp.unlink(missing_ok=True)


def _build_locked(config: BuildConfig, out: OutputDir, started: float, say, progress_factory,
                  allow_empty: bool) -> dict:
    out.meta.mkdir(parents=True, exist_ok=True)
    spill_dir = Path(tempfile.mkdtemp(prefix=".spill-", dir=out.meta))
    try:
        p = prepare(config, spill_dir, say, progress=progress_factory is not None)
        return _finish(p, spill_dir, started, say, progress_factory, allow_empty)
    except OSError as e:  # outside the shard stage; the spill's size is the one figure known now
        if not is_disk_full(e):
            raise
        raise _FullBeforeShards(e, tree_bytes(spill_dir)) from None
    finally:
        shutil.rmtree(spill_dir, ignore_errors=True)


def _finish(p: Prepared, spill_dir: Path, started: float, say, progress_factory, allow_empty: bool) -> dict:
    """The shard stage and the split's record, from a prepared build."""
    todo = _shards_to_build(p, say)
    records = _assemble_and_write(p, todo, spill_dir, progress_factory)
    entry, counts = _split_entry(p, records, started)
    write_split(p.work.out, entry)
    if counts.rows == 0 and not allow_empty:
        raise EmptyBuild(empty_build_message(entry, counts, p.work.out.root))
    return entry.to_dict()


def _shards_to_build(p: Prepared, say) -> list[int]:
    """The wanted shards that are not complete yet; foreign shards refused (or removed with --overwrite)."""
    config, out = p.config, p.work.out
    split, n = config.split, p.work.num_shards
    out.prepare()
    foreign = out.foreign_shards(split, n, p.work.fingerprint)
    if foreign:
        if not config.overwrite:
            raise SyfisError(
                f"{out.data} already holds shards of split {split!r} from a different build "
                f"({', '.join(foreign[:3])}{' …' if len(foreign) > 3 else ''}): use --overwrite to "
                "replace them, or another --out"
            )
        out.remove_split(split)
    wanted = [config.shard_index] if config.shard_index is not None else list(range(n))
    todo = [i for i in wanted if out.complete_record(split, i, n, p.work.fingerprint) is None]
    _remove_temporaries(out, split, n, todo)
    if len(todo) < len(wanted):
        say(f"resuming: {len(wanted) - len(todo)} of {len(wanted)} shards of {split} are already complete")
    return todo


def _assemble_and_write(p: Prepared, todo: list[int], spill_dir: Path, progress_factory) -> list[dict]:
    """Stages plan_shards and assemble_and_write: the records of the shards written now."""
    config, out = p.config, p.work.out
    with p.reports.timed("plan_shards") as r:
        work = plan_shards(p, todo, spill_dir)
        r.inputs, r.outputs = p.scanned.trajectories, len(todo)
    with p.reports.timed("assemble_and_write") as r:
        try:
            records = build_shards(work, todo, config.workers, progress_factory)
        except DiskFull as e:
            n = p.work.num_shards
            _remove_temporaries(out, config.split, n, todo)  # of the workers stopped mid-shard, too
            # the rerun writes the spill (and its buckets) again: measured now, before it is removed
            spill = tree_bytes(spill_dir)
            raise SyfisError(disk_full_message(out, config.split, n, p.work.fingerprint,
                                               p.scanned.trajectories, e, todo, spill)) from None
    if config.workers > 1 and len(todo) > 1:  # the work ran in the workers, not in this process
        r.cpu_seconds = round(sum(rec["cpu_seconds"] for rec in records), 3)
    return records


def _split_entry(p: Prepared, written: list[dict], started: float) -> tuple[SplitEntry, ShardCounts]:
    """The split's info.json entry over every complete shard (written now or by an earlier run)."""
    config, out = p.config, p.work.out
    split, n, fingerprint = config.split, p.work.num_shards, p.work.fingerprint
    records = {i: out.complete_record(split, i, n, fingerprint) for i in range(n)}
    records.update({rec["index"]: rec for rec in written})
    present = [records[i] for i in range(n) if records[i] is not None]
    counts = ShardCounts()
    for rec in present:  # complete_record has checked that each record's counts are of this format
        counts.add(ShardCounts.from_dict(rec["counts"]))
    r = p.reports["assemble_and_write"]
    r.inputs, r.outputs = counts.steps, counts.rows
    r.dropped = dict(sorted(counts.dropped_steps.items()))
    scanned = p.scanned
    entry = SplitEntry.from_counts(
        split,
        counts,
        complete=len(present) == n,
        num_shards=n,
        fingerprint=fingerprint,
        trajectories_in_file=scanned.records,
        trajectories=scanned.trajectories,
        dropped_trajectories=scanned.skipped.sorted_counts(),
        drop_examples=scanned.skipped.first_examples(),
        config=portable_config(config.to_dict(), out.root),
        detector_id=p.landmarks.detector_id,
        inputs=portable_inputs(p.inputs_record, out.root),
        landmark_detection=p.landmarks.detection,
        landmark_selection=p.work.sets.selection.report if p.work.sets.selection is not None else {},
        pipeline=p.reports.as_list(),
        shards=[ShardRecord(rec["file"], split, rec["rows"], rec["sha256"], rec["bytes"]) for rec in present],
        seconds=round(time.perf_counter() - started, 3),
    )
    return entry, counts


def _remove_temporaries(out: OutputDir, split: str, n: int, shards: list[int]) -> None:
    """Temporaries of these shards, ours or an older build's: while this build holds the lock of a shard,
    no other process writes it."""
    for i in shards:
        for tmp in out.temp_files(split, i, n):
            tmp.unlink(missing_ok=True)
