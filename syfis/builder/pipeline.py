"""`syfis build` as a pipeline of small named stages with counted drop reasons.

    read_trajectories → resolve (graphs) → steps → categories → landmarks → sets → assemble+write

The first stages run once per build on compact arrays; per-key work (categories, landmark sets)
runs once per distinct key; the last stage runs per shard — contiguous blocks of the trajectories
sorted by id — in ``--workers`` processes, chunk by chunk, so memory stays flat. Because every
random draw is keyed by (seed, split, traj_id, step) the rows do not depend on workers or shards.
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing
import os
import platform
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from syfis import __version__
from syfis.builder import assembly, draws
from syfis.builder.columns import WRITE_SCHEMA, Dictionaries, Template, chunk_table
from syfis.builder.config import BuildConfig
from syfis.builder.keyed import OK, KeyedSets, keyed_sets, move_categories, views_of_keys
from syfis.builder.output import OutputDir, is_disk_full, write_card, write_json_atomic
from syfis.builder.steps import expand
from syfis.builder.trajectories import Resolved, read_trajectories, resolve
from syfis.builder.verbs import PhraseIndex
from syfis.dataset import (
    INFO_FORMAT,
    SCHEMA,
    SCHEMA_VERSION,
    ShardCounts,
    ShardRecord,
    SplitEntry,
    portable_path,
)
from syfis.errors import DataError, SyfisError
from syfis.geometry import NUM_VIEWS
from syfis.hashing import sha256_file

CHUNK_TRAJECTORIES = 16_384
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
REASON_NO_PHRASES = "category_has_no_phrases"


@dataclass
class StageReport:
    """What one stage took in, passed on, and dropped (by reason)."""

    name: str
    inputs: int = 0
    outputs: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0
    examples: dict[str, str] = field(default_factory=dict)
    peak_rss_mb: float = 0.0  # of this process, when the stage ended
    # CPU seconds (user + sys, all threads; for the shard stage summed over the worker processes):
    # on a shared machine wall seconds depend on the load, CPU seconds much less.
    cpu_seconds: float = 0.0


@dataclass
class Prepared:
    """Everything the shard stage needs; built once in the parent, inherited by forked workers."""

    config: BuildConfig
    out: OutputDir
    resolved: Resolved
    phrases: PhraseIndex
    move_keys: np.ndarray
    move_category: np.ndarray
    keyed: KeyedSets
    reason_names: list[str]
    reason_code: np.ndarray  # per keyed row
    dicts: Dictionaries
    template: Template
    num_shards: int
    fingerprint: str
    inputs: dict
    detector_id: dict
    resolved_config: dict
    reports: list[StageReport]
    sample_world: bool
    landmark_counts: dict


def _stage(reports: list[StageReport], name: str):
    report = StageReport(name)
    reports.append(report)
    report.seconds = -time.perf_counter()
    report.cpu_seconds = -time.process_time()
    return report


def _end(report: StageReport) -> None:
    import resource

    report.seconds += time.perf_counter()
    report.cpu_seconds = round(report.cpu_seconds + time.process_time(), 3)
    report.peak_rss_mb = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)


def _digest(obj: object) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def resolve_inputs(config: BuildConfig, say) -> tuple[object | None, Path, bool]:
    """The data dir (or the sample world), the trajectory file, and whether it is the sample world."""
    from syfis.datadir import DataDir

    sample = False
    if config.data_dir is not None:
        data = DataDir.open(config.data_dir)
    else:
        from syfis.sample import default_sample_world

        data = default_sample_world()
        sample = True
        say(
            f"[yellow]No --data-dir given: building the built-in sample world at {data.root} "
            "(synthetic houses, not R2R).[/]"
        )
    if config.trajectories is not None:
        traj_file = Path(config.trajectories)
    else:
        traj_file = data.r2r_file(config.split)
        if not traj_file.is_file():
            have = ", ".join(data.splits()) or "none"
            raise DataError(
                traj_file,
                "",
                f"no R2R file for split {config.split!r} (splits here: {have})",
                "pass --trajectories FILE for other R2R-format files, e.g. an augmentation set",
            )
    return data, traj_file, sample


def _phrase_index(config: BuildConfig) -> tuple[PhraseIndex, dict]:
    from syfis.motion import CATEGORIES, PhraseBook
    from syfis.motion.phrasebook import SUPPLEMENT_FILE, VERBS_FILE, default_vocab_dir

    book = PhraseBook.load(config.phrases)
    main = Path(config.phrases) if config.phrases else default_vocab_dir() / VERBS_FILE
    files = {main.name: sha256_file(main)}
    if (main.parent / SUPPLEMENT_FILE).is_file():
        files[SUPPLEMENT_FILE] = sha256_file(main.parent / SUPPLEMENT_FILE)
    # A build draws motion indicators: each phrase with its spatial indicator ("turn left towards").
    return PhraseIndex.build(CATEGORIES, book.indicators, book.verb_of), files


def _detector(config: BuildConfig, data, out: OutputDir):
    """The landmark source: (lookup, detector id, counts). Runs detection for views not in the table."""
    from syfis.landmarks import LandmarkTable, make_detector

    table_path = Path(config.landmark_table) if config.landmark_table else None
    if (
        config.detector is None
        and table_path is not None
        and (table_path.is_file() or table_path.with_name(table_path.name + ".parts").is_dir())
    ):
        table = LandmarkTable.read(table_path)
        return table, None, table_path
    name = config.detector
    if name is None:
        name = "annotations" if data is not None and data.annotations_dir.is_dir() else "clip"
    options = dict(config.detector_options)
    if name == "annotations" and "annotations" not in options:
        if data is None or not data.annotations_dir.is_dir():
            raise SyfisError("the annotations detector needs --annotations DIR (REVERIE BBox files)")
        options["annotations"] = str(data.annotations_dir)
    if name == "clip" and "views" not in options and "image_embeddings" not in options and data is not None:
        dirs = data.views_dirs()
        if dirs:
            options["views"] = str(dirs[0])
    detector = make_detector(name, **options)
    table_path = table_path or out.root / "landmarks" / f"{name}.parquet"
    return None, detector, table_path


def prepare(config: BuildConfig, say=print, progress: bool = True) -> Prepared:
    """Run the once-per-build stages."""
    from syfis.graph import GraphStore
    from syfis.landmarks import detect
    from syfis.motion import MotionRule
    from syfis.motion.rules import DEFAULT_THETA_E_DEG, DEFAULT_THETA_H_DEG

    reports: list[StageReport] = []
    out = OutputDir(config.out)
    template = Template.parse(config.template)
    rule = MotionRule(
        config.motion_rule,
        DEFAULT_THETA_H_DEG if config.theta_h_deg is None else config.theta_h_deg,
        DEFAULT_THETA_E_DEG if config.theta_e_deg is None else config.theta_e_deg,
    )
    data, traj_file, sample = resolve_inputs(config, say)
    # The input checksum (a few hundred MB at PREVALENT scale) is hashed in a thread while the
    # file is parsed: hashlib and file reads release the GIL. It is joined before any fork.
    hasher = ThreadPoolExecutor(1)
    traj_sha256 = hasher.submit(sha256_file, traj_file) if traj_file.is_file() else None

    r = _stage(reports, "read_trajectories")
    raw = read_trajectories(traj_file)
    r.inputs = r.outputs = len(raw)
    _end(r)
    if len(raw) == 0:
        raise DataError(traj_file, "", "the trajectory file holds no trajectories")

    r = _stage(reports, "resolve_against_graphs")
    store = GraphStore(data.connectivity_dir)
    resolved = resolve(raw, store)
    del raw
    r.inputs, r.outputs = reports[0].outputs, len(resolved.trajectories)
    r.dropped, r.examples = dict(sorted(resolved.skipped.items())), resolved.examples
    _end(r)
    trajs, index = resolved.trajectories, resolved.index
    if len(trajs) == 0:
        raise SyfisError(
            f"no trajectory of {traj_file} fits the graphs: "
            + ", ".join(f"{k}: {v}" for k, v in resolved.skipped.items())
        )

    r = _stage(reports, "steps")
    # Distinct keys as marks over the dense key spaces (np.unique over 7 M steps costs seconds).
    seen_sets = np.zeros(index.num_vps * NUM_VIEWS, dtype=bool)
    seen_moves = np.zeros(max(1, len(index.edge_src)) * NUM_VIEWS * 2 + 1, dtype=bool)
    for lo in range(0, len(trajs), CHUNK_TRAJECTORIES):
        steps = expand(trajs.subset(np.arange(lo, min(len(trajs), lo + CHUNK_TRAJECTORIES))), index)
        seen_sets[steps.set_key] = True
        seen_moves[steps.move_key + 1] = True
        r.outputs += len(steps)
    set_key_all = np.flatnonzero(seen_sets)
    move_key_all = np.flatnonzero(seen_moves) - 1
    del seen_sets, seen_moves
    r.inputs = len(trajs)
    _end(r)

    r = _stage(reports, "categories")
    phrases, phrase_files = _phrase_index(config)
    move_cat = move_categories(move_key_all, index, rule, phrases.categories)
    r.inputs = r.outputs = len(move_key_all)
    _end(r)

    r = _stage(reports, "landmarks")
    table, detector, table_path = _detector(config, data, out)
    views = views_of_keys(set_key_all, index)
    landmark_counts: dict = {"needed": len(views)}
    if detector is not None:
        say(f"landmarks: {len(views):,} views needed, detector {detector.name}, table {table_path}")
        table, counts = detect(views, detector, table_path, progress=progress)
        landmark_counts = {**dict(counts), "examples": counts.examples}
    detector_id = dict(table.detector_id)
    r.inputs, r.outputs = len(views), sum(1 for v in views if table.lookup(*v) is not None)
    if r.inputs != r.outputs:
        r.dropped = {"view_not_in_table": r.inputs - r.outputs}
    _end(r)

    r = _stage(reports, "landmark_sets")
    keyed = keyed_sets(set_key_all, index, table.lookup, config.no_distinctive)
    del table
    reason_names = [OK] + sorted(set(keyed.reason) - {OK}) + [REASON_NO_PHRASES]
    code_of = {name: i for i, name in enumerate(reason_names)}
    reason_code = np.array([code_of[x] for x in keyed.reason], dtype=np.int64)
    r.inputs = len(keyed.keys)
    r.outputs = int((reason_code == 0).sum())
    r.dropped = dict(sorted(Counter(x for x in keyed.reason if x != OK).items()))
    _end(r)

    n_shards = config.num_shards or max(1, math.ceil(len(trajs) / config.trajectories_per_shard))
    traj_digest = traj_sha256.result() if traj_sha256 is not None else sha256_file(traj_file)
    hasher.shutdown()
    connectivity = {scan: sha256_file(store.path_of(scan)) for scan in index.scans}
    inputs = {
        "trajectories": {
            "file": str(traj_file),
            "sha256": traj_digest,
            "records": reports[0].inputs,
        },
        "connectivity": {"scans": len(connectivity), "sha256": _digest(connectivity)},
        "motion_phrases": phrase_files,
        "landmark_table": {"file": str(table_path), "lookups_sha256": keyed.digest},
        "data_dir": str(data.root),
        "sample_world": sample,
    }
    resolved_config = {
        **config.rows_config(),
        "theta_h_deg": rule.theta_h_deg,
        "theta_e_deg": rule.theta_e_deg,
        "num_shards": n_shards,
        "data_dir": str(data.root),
        "trajectories": str(traj_file),
        "landmark_table": str(table_path),
        "detector": detector_id.get("detector"),
        "workers": config.workers,
        "out": str(out.root),
    }
    fingerprint = _digest(
        {
            "schema": SCHEMA_VERSION,
            "syfis": __version__,
            "config": config.rows_config(),
            "num_shards": n_shards,
            "rule": asdict(rule),
            "inputs": {k: inputs[k] for k in ("connectivity", "motion_phrases", "landmark_table")},
            "trajectories": inputs["trajectories"]["sha256"],
            "detector": detector_id,
        }
    )
    return Prepared(
        config,
        out,
        resolved,
        phrases,
        move_key_all,
        move_cat,
        keyed,
        reason_names,
        reason_code,
        Dictionaries(index, phrases, keyed.labels, keyed),
        template,
        n_shards,
        fingerprint,
        inputs,
        detector_id,
        resolved_config,
        reports,
        sample,
        landmark_counts,
    )


# --- the shard stage -------------------------------------------------------------------------------


def shard_bounds(n: int, num_shards: int, i: int) -> tuple[int, int]:
    """Trajectories [lo, hi) of shard i: contiguous blocks of the sorted trajectories."""
    return i * n // num_shards, (i + 1) * n // num_shards


def category_of(p: Prepared, move_keys: np.ndarray) -> np.ndarray:
    """Category id per step from its move key (−1 = STOP), through a dense table over the key space."""
    lut = p.__dict__.get("_move_lut")
    if lut is None:
        moves = p.move_keys >= 0
        lut = np.full(int(p.move_keys.max(initial=0)) + 2, -1, dtype=np.int8)
        lut[p.move_keys[moves] + 1] = p.move_category[moves]
        lut[0] = p.phrases.category_id("STOP")
        p.__dict__["_move_lut"] = lut
    return lut[move_keys + 1].astype(np.int64)


def assemble_chunk(p: Prepared, lo: int, hi: int, stats: ShardCounts):
    """The table of trajectories [lo, hi) (sorted order), updating ``stats``."""
    cfg = p.config
    trajs = p.resolved.trajectories.subset(np.arange(lo, hi))
    index = p.resolved.index
    steps = expand(trajs, index)
    category = category_of(p, steps.move_key)
    key_rows = p.keyed.rows_of(steps.set_key)
    code = p.reason_code[key_rows]
    code = np.where((code == 0) & (p.phrases.count[category] == 0), len(p.reason_names) - 1, code)
    keep = np.flatnonzero(code == 0)
    dropped = stats.dropped_steps
    for c, count in enumerate(np.bincount(code, minlength=len(p.reason_names)).tolist()):
        if c and count:
            dropped[p.reason_names[c]] = dropped.get(p.reason_names[c], 0) + count
    # Draws only for the rows that are written: "no repeated phrase in a trajectory" is about its rows.
    traj_keys = draws.trajectory_keys(cfg.seed, cfg.split, trajs.traj_id, trajs.numbers())
    streams = draws.step_streams(traj_keys[steps.traj[keep]], steps.step[keep])
    kept_verbs = assembly.draw_verbs(
        p.phrases, category[keep], steps.traj[keep], steps.step[keep], streams, cfg.negatives
    )
    kr = key_rows[keep]
    k = p.keyed
    negatives = assembly.draw_negative_landmarks(
        streams,
        k.hard_flat,
        k.hard_start[kr],
        k.hard_size[kr],
        k.easy_flat,
        k.easy_start[kr],
        k.easy_size[kr],
        cfg.negatives,
        cfg.hard_negatives,
    )
    kept = steps.take(keep)
    table = chunk_table(
        cfg.split, trajs, kept, index, k, kr, category[keep], kept_verbs, negatives, p.dicts, p.template
    )
    stats.steps += len(steps)
    stats.rows += len(keep)
    stats.trajectories += len(trajs)
    stats.trajectories_with_rows += int(len(kept) and 1 + np.count_nonzero(np.diff(kept.traj)))
    stats.fallback += int(k.fallback[kr].sum())
    stats.anchor_missing += int((kept_verbs.anchor < 0).sum())
    stats.hard_negatives += int(negatives.hard.sum())
    stats.easy_negatives += int((negatives.labels >= 0).sum() - negatives.hard.sum())
    cats = stats.categories
    for c, count in enumerate(np.bincount(category[keep], minlength=len(p.phrases.categories)).tolist()):
        if count:
            cats[p.phrases.categories[c]] = cats.get(p.phrases.categories[c], 0) + count
    by_k = stats.rows_by_num_negatives
    for c, count in enumerate(np.bincount(negatives.count, minlength=cfg.negatives + 1).tolist()):
        if count:
            by_k[str(c)] = by_k.get(str(c), 0) + count
    return table


# zstd level 1 (Arrow's default) and 1 MiB pages: higher levels cost more CPU than they save in bytes.
PAGE_BYTES = 1 << 20


def open_writer(path: Path, fingerprint: str):
    """A Parquet writer for shards: dictionary arrays in, plain :data:`SCHEMA` types for readers.

    The Arrow schema is not stored (it would make readers return dictionary columns); Parquet's own
    logical types give back exactly :data:`SCHEMA`. Fingerprint and schema version go into the
    file's key-value metadata.
    """
    import pyarrow.parquet as pq

    writer = pq.ParquetWriter(
        path,
        WRITE_SCHEMA,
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
    parent can say roughly how much space the rest of the build needs.
    """

    def __init__(self, folder: str, index: int, bytes_per_trajectory: float) -> None:
        super().__init__(folder, index, bytes_per_trajectory)
        self.folder, self.index, self.bytes_per_trajectory = folder, index, bytes_per_trajectory

    def __str__(self) -> str:
        return f"no space left on the device of {self.folder} while writing shard {self.index}"


def build_shard(p: Prepared, i: int, on_chunk=None) -> dict:
    """Write shard i (temp name → completion record → final name) and return its record."""
    split, n = p.config.split, p.num_shards
    lo, hi = shard_bounds(len(p.resolved.trajectories), n, i)
    tmp, final, record_path = (
        p.out.temp_path(split, i, n),
        p.out.shard_path(split, i, n),
        p.out.record_path(split, i, n),
    )
    stats = ShardCounts()
    cpu = time.process_time()
    written = 0  # trajectories whose rows reached the file
    try:
        with open_writer(tmp, p.fingerprint) as writer:
            for start in range(lo, hi, CHUNK_TRAJECTORIES):
                end = min(hi, start + CHUNK_TRAJECTORIES)
                write_chunk(writer, assemble_chunk(p, start, end, stats))
                written = end - lo
                if on_chunk is not None:
                    on_chunk(end - start)
        return _finish_shard(p, i, tmp, final, record_path, stats, cpu, lo, hi)
    except OSError as e:
        size = tmp.stat().st_size if tmp.is_file() else 0
        tmp.unlink(missing_ok=True)
        if not is_disk_full(e):
            raise
        record_path.unlink(missing_ok=True)  # the shard is not complete: its record must not say so
        raise DiskFull(str(p.out.root), i, size / written if written else 0.0) from None


def _finish_shard(p: Prepared, i: int, tmp: Path, final: Path, record_path: Path, stats: ShardCounts,
                  cpu: float, lo: int, hi: int) -> dict:
    n = p.num_shards
    record = {
        "file": final.name,
        "index": i,
        "num_shards": n,
        "fingerprint": p.fingerprint,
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


_PREPARED: Prepared | None = None


def _build_in_worker(i: int) -> dict:
    assert _PREPARED is not None
    return build_shard(_PREPARED, i)


def build_shards(p: Prepared, todo: list[int], progress_factory=None, total: int = 0) -> list[dict]:
    """Build the shards ``todo`` in ``config.workers`` processes (forked, sharing the prepared state).

    The pool is forked before the progress display starts its refresh thread.
    """
    global _PREPARED
    records = []
    show = progress_factory(f"build {p.config.split}", total) if progress_factory else nullcontext()
    workers = min(p.config.workers, len(todo))
    if workers <= 1:
        with show as advance:
            for i in todo:
                records.append(build_shard(p, i, on_chunk=advance))
        return records
    _PREPARED = p
    try:
        ctx = multiprocessing.get_context("fork")
        with ctx.Pool(workers) as pool, show as advance:
            for record in pool.imap_unordered(_build_in_worker, todo):
                records.append(record)
                if advance is not None:
                    lo, hi = record["trajectories"]
                    advance(hi - lo)
    finally:
        _PREPARED = None
    return records


# --- the whole build ------------------------------------------------------------------------------


def package_versions() -> dict:
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for dist in ("syfis", "numpy", "pyarrow"):
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            out[dist] = None
    return out


class EmptyBuild(SyfisError):
    """A build that produced no row at all: almost always a wrong input or option, never what one wants."""


def _portable_inputs(inputs: dict, root: Path) -> dict:
    """``inputs`` with every path as info.json records it (:func:`syfis.dataset.portable_path`)."""
    out = {}
    for key, value in inputs.items():
        if isinstance(value, dict) and isinstance(value.get("file"), str):
            value = {**value, "file": portable_path(value["file"], root)}
        elif key == "data_dir" and isinstance(value, str):
            value = portable_path(value, root)
        out[key] = value
    return out


PATH_CONFIG_KEYS = ("data_dir", "trajectories", "landmark_table", "phrases", "out")


def _portable_config(config: dict, root: Path) -> dict:
    out = dict(config)
    for key in PATH_CONFIG_KEYS:
        if isinstance(out.get(key), str):
            out[key] = portable_path(out[key], root)
    options = out.get("detector_options")
    if isinstance(options, dict):
        out["detector_options"] = {
            k: portable_path(v, root) if isinstance(v, str) and Path(v).exists() else v
            for k, v in options.items()
        }
    return out


def _disk_full_message(p: Prepared, error: DiskFull, todo: list[int]) -> str:
    """One line: the folder, and roughly how much more space the unfinished shards need."""
    n, total = p.num_shards, len(p.resolved.trajectories)
    left = sum(
        hi - lo
        for i in todo
        if p.out.complete_record(p.config.split, i, n, p.fingerprint) is None
        for lo, hi in [shard_bounds(total, n, i)]
    )
    per_traj = error.bytes_per_trajectory
    done = [rec for i in range(n) if (rec := p.out.complete_record(p.config.split, i, n, p.fingerprint))]
    if done:  # finished shards of this build are the better estimate
        size = sum(rec["bytes"] for rec in done)
        trajs = sum(rec["trajectories"][1] - rec["trajectories"][0] for rec in done)
        per_traj = size / trajs if trajs else per_traj
    amount = f"about {_size(per_traj * left)}" if per_traj else "more space (size unknown)"
    return (
        f"no space left on the device of {p.out.root}: the build needs {amount} for the {left:,} "
        f"trajectories still to write ({_size(p.out.free_bytes())} free now); temporaries were removed — "
        "free space and rerun the same command, complete shards are kept"
    )


def _size(n: float) -> str:
    return f"{n / 2**30:,.1f} GiB" if n >= 2**30 else f"{n / 2**20:,.1f} MiB"


def run_build(config: BuildConfig, say=print, progress_factory=None, allow_empty: bool = False) -> dict:
    """Build (or resume) one split into ``config.out``; returns the split's entry of info.json.

    Holds the folder's build lock for the split (or the shard of ``--shard-index``) throughout;
    a build with no row at all raises :class:`EmptyBuild` (after writing info.json) unless
    ``allow_empty``.
    """
    out = OutputDir(config.out)
    with out.build_lock(config.split, config.shard_index):
        try:
            return _run_build(config, say, progress_factory, allow_empty)
        except OSError as e:  # outside the shard stage (e.g. the landmark table): no estimate
            if not is_disk_full(e):
                raise
            where = f" writing {e.filename}" if e.filename else ""
            raise SyfisError(
                f"no space left on the device of {out.root}{where}: free space and rerun the same command, "
                "complete shards and detected landmarks are kept"
            ) from None


def _run_build(config: BuildConfig, say, progress_factory, allow_empty: bool) -> dict:
    started = time.perf_counter()
    p = prepare(config, say, progress=progress_factory is not None)
    out, split, n = p.out, config.split, p.num_shards
    out.prepare()
    foreign = out.foreign_shards(split, n, p.fingerprint)
    if foreign:
        if not config.overwrite:
            raise SyfisError(
                f"{out.data} already holds shards of split {split!r} from a different build "
                f"({', '.join(foreign[:3])}{' …' if len(foreign) > 3 else ''}): use --overwrite to "
                "replace them, or another --out"
            )
        out.remove_split(split)
    wanted = [config.shard_index] if config.shard_index is not None else list(range(n))
    done = {i: out.complete_record(split, i, n, p.fingerprint) for i in wanted}
    todo = [i for i in wanted if done[i] is None]
    for i in todo:  # ours or an older build's; a running build of the same shard would hold the lock
        for tmp in out.temp_files(split, i, n):
            tmp.unlink(missing_ok=True)
    if len(todo) < len(wanted):
        say(f"resuming: {len(wanted) - len(todo)} of {len(wanted)} shards of {split} are already complete")
    total = sum(
        shard_bounds(len(p.resolved.trajectories), n, i)[1]
        - shard_bounds(len(p.resolved.trajectories), n, i)[0]
        for i in todo
    )
    r = _stage(p.reports, "assemble_and_write")
    try:
        records = build_shards(p, todo, progress_factory if todo else None, total)
    except DiskFull as e:
        raise SyfisError(_disk_full_message(p, e, todo)) from None
    _end(r)
    if config.workers > 1 and len(todo) > 1:  # the work ran in the workers, not in this process
        r.cpu_seconds = round(sum(rec["cpu_seconds"] for rec in records), 3)
    for rec in records:
        done[rec["index"]] = rec
    all_records = {i: out.complete_record(split, i, n, p.fingerprint) for i in range(n)}
    all_records.update({i: rec for i, rec in done.items() if rec is not None})
    present = [all_records[i] for i in range(n) if all_records[i] is not None]
    counts = ShardCounts()
    for rec in present:
        counts.add(ShardCounts.from_dict(rec["counts"]))
    r.inputs, r.outputs = counts.steps, counts.rows
    r.dropped = dict(sorted(counts.dropped_steps.items()))
    entry = SplitEntry.from_counts(
        split,
        counts,
        complete=len(present) == n,
        num_shards=n,
        fingerprint=p.fingerprint,
        trajectories_in_file=p.reports[0].inputs,
        trajectories=len(p.resolved.trajectories),
        dropped_trajectories=dict(sorted(p.resolved.skipped.items())),
        drop_examples=p.resolved.examples,
        config=_portable_config(p.resolved_config, out.root),
        detector_id=p.detector_id,
        inputs=_portable_inputs(p.inputs, out.root),
        landmark_detection=p.landmark_counts,
        pipeline=[asdict(s) for s in p.reports],
        shards=[ShardRecord(rec["file"], split, rec["rows"], rec["sha256"], rec["bytes"]) for rec in present],
        seconds=round(time.perf_counter() - started, 3),
    )
    with out.locked():
        info = out.read_info()
        info.format, info.schema_version = INFO_FORMAT, SCHEMA_VERSION
        info.columns = {f.name: str(f.type) for f in SCHEMA}
        info.packages = package_versions()
        info.splits[split] = entry
        out.write_info(info)
        write_card(out, info)
    if counts.rows == 0 and not allow_empty:
        dropped = sorted(
            {**entry.dropped_steps, **{f"trajectory {k}": v for k, v in entry.dropped_trajectories.items()}}
            .items(), key=lambda kv: -kv[1],
        )
        why = ", ".join(f"{k}: {v:,}" for k, v in dropped[:4]) or "no steps"
        raise EmptyBuild(
            f"the build of {split} into {out.root} wrote 0 rows from {counts.steps:,} steps "
            f"(dropped {why}); check the inputs and options (see meta/info.json), or pass --allow-empty "
            "if an empty split is what you want"
        )
    return entry.to_dict()
