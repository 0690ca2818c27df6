"""`syfis build` as a pipeline of named stages, each with a typed result and a counted report.

    open_inputs → scan_trajectories (:mod:`.scan`: read → resolve against graphs → steps, chunk by
    chunk, spilled to disk) → categories → landmarks → landmark_sets → plan_shards →
    assemble_and_write (:mod:`.shards`, per shard)

Reading streams: each chunk of the trajectory file is resolved, its distinct step keys marked and
its trajectories appended to a spill file, so no stage holds the whole file. Per-key work
(categories, landmark sets) runs once per distinct key; the last stage runs per shard — contiguous
blocks of the trajectories sorted by id — in ``--workers`` processes (:mod:`.executor`), chunk by
chunk. Because every random draw is keyed by (seed, split, traj_id, step) the rows do not depend on
workers, shards or chunking.
"""

from __future__ import annotations

import hashlib
import json
import math
import platform
import shutil
import tempfile
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from syfis import __version__
from syfis.builder.columns import Dictionaries, Template
from syfis.builder.config import DETECTOR_OPTIONS, PATH_FLAGS, BuildConfig
from syfis.builder.keyed import OK, KeyedSets, keyed_sets, move_categories, views_of_keys
from syfis.builder.output import OutputDir, is_disk_full, write_card
from syfis.builder.reports import Reports
from syfis.builder.scan import Numbering, Scanned, final_numbering, scan_trajectories
from syfis.builder.shards import DiskFull, build_shard, build_shards, shard_bounds
from syfis.builder.spill import ShardSource
from syfis.builder.verbs import PhraseIndex
from syfis.builder.world import GraphIndex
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
from syfis.hashing import sha256_file

REASON_NO_PHRASES = "category_has_no_phrases"


def _digest(obj: object) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


# --- stage 0: inputs ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Inputs:
    """Where the build reads from: the data dir (or the sample world) and the trajectory file."""

    data: object  # syfis.datadir.DataDir
    trajectories: Path
    sample_world: bool


def open_inputs(config: BuildConfig, say) -> Inputs:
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
    return Inputs(data, traj_file, sample)


# --- stage 2: per-key work: categories, landmarks, landmark sets ---------------------------------


@dataclass(frozen=True)
class Categories:
    """Motion phrases and the category of every distinct move key (a dense lookup table)."""

    phrases: PhraseIndex
    phrase_files: dict[str, str]  # file name -> sha256
    move_lut: np.ndarray  # category id at move key + 1 (slot 0 = STOP)

    def of(self, move_keys: np.ndarray) -> np.ndarray:
        return self.move_lut[move_keys + 1].astype(np.int64)


def _phrase_index(phrases_file: str | None) -> tuple[PhraseIndex, dict]:
    from syfis.motion import CATEGORIES, PhraseBook
    from syfis.motion.phrasebook import SUPPLEMENT_FILE, VERBS_FILE, default_vocab_dir

    book = PhraseBook.load(phrases_file)
    main = Path(phrases_file) if phrases_file else default_vocab_dir() / VERBS_FILE
    files = {main.name: sha256_file(main)}
    if (main.parent / SUPPLEMENT_FILE).is_file():
        files[SUPPLEMENT_FILE] = sha256_file(main.parent / SUPPLEMENT_FILE)
    # A build draws motion indicators: each phrase with its spatial indicator ("turn left towards").
    return PhraseIndex.build(CATEGORIES, book.indicators, book.verb_of), files


def categories_stage(config: BuildConfig, rule, index: GraphIndex, move_keys: np.ndarray,
                     reports: Reports) -> Categories:
    with reports.timed("categories") as r:
        phrases, files = _phrase_index(config.phrases)
        move_cat = move_categories(move_keys, index, rule, phrases.categories)
        r.inputs = r.outputs = len(move_keys)
        moves = move_keys >= 0
        lut = np.full(int(move_keys.max(initial=0)) + 2, -1, dtype=np.int8)
        lut[move_keys[moves] + 1] = move_cat[moves]
        lut[0] = phrases.category_id("STOP")
    return Categories(phrases, files, lut)


@dataclass(frozen=True)
class Landmarks:
    """The landmark lookup of the build and where it came from."""

    table: object  # syfis.landmarks.LandmarkTable (None once the landmark sets are built)
    table_path: Path
    detector_id: dict
    detection: dict  # counts of the detection run (views needed, cached, computed, skipped)


def resolve_detector(config: BuildConfig, inputs: Inputs, out: OutputDir) -> BuildConfig:
    """The config with the detector, its default folders and the landmark table path filled in.

    A given ``--landmark-table`` that exists, with no ``--detector``, is used as it is (detector None).
    """
    table_path = Path(config.landmark_table) if config.landmark_table else None
    if (
        config.detector is None
        and table_path is not None
        and (table_path.is_file() or table_path.with_name(table_path.name + ".parts").is_dir())
    ):
        return config
    data = inputs.data
    name = config.detector
    if name is None:
        name = "annotations" if data.annotations_dir.is_dir() else "clip"
    options = config.detector_options or DETECTOR_OPTIONS[name]()
    if name != options.NAME:
        flags = ", ".join(f"--{k.replace('_', '-')}" for k in options.detector_flags())
        raise SyfisError(
            f"{flags}: options of the {options.NAME} detector, but without --detector this data dir "
            f"uses the {name} detector (pass --detector {options.NAME})"
        )
    if name == "annotations" and options.annotations is None:
        if not data.annotations_dir.is_dir():
            raise SyfisError("the annotations detector needs --annotations DIR (REVERIE BBox files)")
        options = replace(options, annotations=str(data.annotations_dir))
    if name == "clip" and options.views is None and options.image_embeddings is None:
        dirs = data.views_dirs()
        if dirs:
            options = replace(options, views=str(dirs[0]))
    table_path = table_path or out.root / "landmarks" / f"{name}.parquet"
    return replace(config, detector=name, detector_options=options, landmark_table=str(table_path))


def landmarks_stage(config: BuildConfig, index: GraphIndex, set_keys: np.ndarray, reports: Reports,
                    say, progress: bool) -> Landmarks:
    """Look up (detecting what the table lacks) every view the landmark sets need."""
    from syfis.landmarks import LandmarkTable, detect, make_detector

    with reports.timed("landmarks") as r:
        views = views_of_keys(set_keys, index)
        table_path = Path(config.landmark_table)
        detection: dict = {"needed": len(views)}
        if config.detector is None:
            table = LandmarkTable.read(table_path)
        else:
            kwargs = config.detector_options.detector_kwargs()
            if config.top_k is not None:
                kwargs["top_k"] = config.top_k
            detector = make_detector(config.detector, **kwargs)
            say(f"landmarks: {len(views):,} views needed, detector {detector.name}, table {table_path}")
            table, counts = detect(views, detector, table_path, progress=progress)
            detection = {**dict(counts), "examples": counts.examples}
        r.inputs, r.outputs = len(views), sum(1 for v in views if table.lookup(*v) is not None)
        if r.inputs != r.outputs:
            r.dropped = {"view_not_in_table": r.inputs - r.outputs}
    return Landmarks(table, table_path, dict(table.detector_id), detection)


@dataclass(frozen=True)
class SetTables:
    """Landmark sets of every distinct set key and the drop reason of each (0 = has a positive)."""

    keyed: KeyedSets
    reason_names: list[str]  # [OK, reasons of keyed sets..., REASON_NO_PHRASES]
    reason_code: np.ndarray  # per keyed row


def landmark_sets_stage(config: BuildConfig, index: GraphIndex, set_keys: np.ndarray, landmarks: Landmarks,
                        reports: Reports) -> SetTables:
    with reports.timed("landmark_sets") as r:
        keyed = keyed_sets(set_keys, index, landmarks.table.lookup, config.no_distinctive)
        reason_names = [OK] + sorted(set(keyed.reason) - {OK}) + [REASON_NO_PHRASES]
        code_of = {name: i for i, name in enumerate(reason_names)}
        reason_code = np.array([code_of[x] for x in keyed.reason], dtype=np.int64)
        r.inputs = len(keyed.keys)
        r.outputs = int((reason_code == 0).sum())
        r.dropped = dict(sorted(Counter(x for x in keyed.reason if x != OK).items()))
    return SetTables(keyed, reason_names, reason_code)


# --- stage 3: the plan of the shards (stage 1 is syfis.builder.scan, stage 4 syfis.builder.shards) ---


@dataclass(frozen=True)
class ShardWork:
    """Everything a shard needs (read-only; forked workers share it): the task of the executor."""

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
        scanned = scan_trajectories(file, inputs.data.connectivity_dir, spill_dir, reports)
        traj_digest = traj_sha256.result() if traj_sha256 is not None else sha256_file(inputs.trajectories)
    numbering = final_numbering(scanned)
    index = numbering.index
    set_keys, move_keys = numbering.set_keys(scanned.set_keys), numbering.move_keys(scanned.move_keys)
    categories = categories_stage(config, rule, index, move_keys, reports)
    landmarks = landmarks_stage(config, index, set_keys, reports, say, progress)
    sets = landmark_sets_stage(config, index, set_keys, landmarks, reports)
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
    started = time.perf_counter()
    out = OutputDir(config.out)
    created = [d for d in (out.root, out.meta) if not d.exists()]
    try:
        with out.build_lock(config.split, config.shard_index):
            try:
                return _build_locked(config, out, started, say, progress_factory, allow_empty)
            except OSError as e:  # outside the shard stage (e.g. the landmark table, the spill): no estimate
                if not is_disk_full(e):
                    raise
                where = f" writing {e.filename}" if e.filename else ""
                raise SyfisError(
                    f"no space left on the device of {out.root}{where}: free space and rerun the same "
                    "command, complete shards and detected landmarks are kept"
                ) from None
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
    finally:
        shutil.rmtree(spill_dir, ignore_errors=True)


def _finish(p: Prepared, spill_dir: Path, started: float, say, progress_factory, allow_empty: bool) -> dict:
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
    done = {i: out.complete_record(split, i, n, p.work.fingerprint) for i in wanted}
    todo = [i for i in wanted if done[i] is None]
    _remove_temporaries(out, split, n, todo)
    if len(todo) < len(wanted):
        say(f"resuming: {len(wanted) - len(todo)} of {len(wanted)} shards of {split} are already complete")
    with p.reports.timed("plan_shards") as r:
        work = plan_shards(p, todo, spill_dir)
        r.inputs, r.outputs = p.scanned.trajectories, len(todo)
    with p.reports.timed("assemble_and_write") as r:
        try:
            records = build_shards(work, todo, config.workers, progress_factory)
        except DiskFull as e:
            _remove_temporaries(out, split, n, todo)  # of the workers stopped mid-shard, too
            raise SyfisError(_disk_full_message(p, e, todo)) from None
    if config.workers > 1 and len(todo) > 1:  # the work ran in the workers, not in this process
        r.cpu_seconds = round(sum(rec["cpu_seconds"] for rec in records), 3)
    for rec in records:
        done[rec["index"]] = rec
    all_records = {i: out.complete_record(split, i, n, p.work.fingerprint) for i in range(n)}
    all_records.update({i: rec for i, rec in done.items() if rec is not None})
    present = [all_records[i] for i in range(n) if all_records[i] is not None]
    counts = ShardCounts()
    for rec in present:  # complete_record has checked that each record's counts are of this format
        counts.add(ShardCounts.from_dict(rec["counts"]))
    r.inputs, r.outputs = counts.steps, counts.rows
    r.dropped = dict(sorted(counts.dropped_steps.items()))
    scanned = p.scanned
    entry = SplitEntry.from_counts(
        split,
        counts,
        complete=len(present) == n,
        num_shards=n,
        fingerprint=p.work.fingerprint,
        trajectories_in_file=scanned.records,
        trajectories=scanned.trajectories,
        dropped_trajectories=scanned.skipped.sorted_counts(),
        drop_examples=scanned.skipped.first_examples(),
        config=_portable_config(config.to_dict(), out.root),
        detector_id=p.landmarks.detector_id,
        inputs=_portable_inputs(p.inputs_record, out.root),
        landmark_detection=p.landmarks.detection,
        pipeline=p.reports.as_list(),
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


def _remove_temporaries(out: OutputDir, split: str, n: int, shards: list[int]) -> None:
    """Temporaries of these shards, ours or an older build's: while this build holds the lock of a shard,
    no other process writes it."""
    for i in shards:
        for tmp in out.temp_files(split, i, n):
            tmp.unlink(missing_ok=True)


# --- what info.json records: portable paths; the disk-full message -------------------------------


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


def _portable_config(config: dict, root: Path) -> dict:
    """The config as info.json records it: path flags portable (a ``--clip-pretrained`` checkpoint too)."""

    def portable(key: str, value: object) -> object:
        if not isinstance(value, str):
            return value
        is_path = key in PATH_FLAGS or (key == "clip_pretrained" and Path(value).is_file())
        return portable_path(value, root) if is_path else value

    out = {k: portable(k, v) for k, v in config.items()}
    if isinstance(out.get("detector_options"), dict):
        out["detector_options"] = {k: portable(k, v) for k, v in out["detector_options"].items()}
    return out


def _disk_full_message(p: Prepared, error: DiskFull, todo: list[int]) -> str:
    """One line: the folder, and roughly how much more space the unfinished shards need."""
    out, split, n, fingerprint = p.work.out, p.config.split, p.work.num_shards, p.work.fingerprint
    total = p.scanned.trajectories
    left = sum(
        hi - lo
        for i in todo
        if out.complete_record(split, i, n, fingerprint) is None
        for lo, hi in [shard_bounds(total, n, i)]
    )
    per_traj = error.bytes_per_trajectory
    done = [rec for i in range(n) if (rec := out.complete_record(split, i, n, fingerprint))]
    if done:  # finished shards of this build are the better estimate
        size = sum(rec["bytes"] for rec in done)
        trajs = sum(rec["trajectories"][1] - rec["trajectories"][0] for rec in done)
        per_traj = size / trajs if trajs else per_traj
    amount = f"about {_size(per_traj * left)}" if per_traj else "more space (size unknown)"
    return (
        f"no space left on the device of {out.root}: the build needs {amount} for the {left:,} "
        f"trajectories still to write ({_size(out.free_bytes())} free now); temporaries were removed — "
        "free space and rerun the same command, complete shards are kept"
    )


def _size(n: float) -> str:
    return f"{n / 2**30:,.1f} GiB" if n >= 2**30 else f"{n / 2**20:,.1f} MiB"
