"""`syfis build` as a pipeline of named stages, each with a typed result and a counted report.

    open_inputs → scan_trajectories (read → resolve against graphs → steps, chunk by chunk, spilled
    to disk) → categories → landmarks → landmark_sets → plan_shards → assemble_and_write (per shard)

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
import os
import platform
import shutil
import tempfile
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager, nullcontext
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from syfis import __version__
from syfis.builder import assembly, draws
from syfis.builder.columns import SCHEMA, SCHEMA_VERSION, WRITE_SCHEMA, Dictionaries, Template, chunk_table
from syfis.builder.config import DETECTOR_OPTIONS, BuildConfig
from syfis.builder.executor import Executor
from syfis.builder.keyed import OK, KeyedSets, keyed_sets, move_categories, views_of_keys
from syfis.builder.output import INFO_FORMAT, OutputDir, write_card, write_json_atomic
from syfis.builder.spill import ShardSource, Spill, SpillWriter, to_trajectories
from syfis.builder.steps import expand
from syfis.builder.trajectories import (
    LayoutChanged,
    SeenIds,
    Trajectories,
    natural_order,
    read_chunks,
    resolve_chunk,
)
from syfis.builder.verbs import PhraseIndex
from syfis.builder.world import GraphCatalog, GraphIndex
from syfis.counts import Counts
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

    def count(self, dropped: Counts) -> None:
        self.dropped, self.examples = dropped.sorted_counts(), dropped.first_examples()


class Reports:
    """The stage reports of one build, in pipeline order; :meth:`timed` adds a stretch of work."""

    def __init__(self) -> None:
        self.stages: dict[str, StageReport] = {}

    def __getitem__(self, name: str) -> StageReport:
        if name not in self.stages:
            self.stages[name] = StageReport(name)
        return self.stages[name]

    @contextmanager
    def timed(self, name: str):
        """Time a stretch of stage ``name`` (stages that run interleaved, chunk by chunk, add up)."""
        import resource

        report = self[name]
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            yield report
        finally:
            report.seconds += time.perf_counter() - wall
            report.cpu_seconds = round(report.cpu_seconds + time.process_time() - cpu, 3)
            report.peak_rss_mb = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)

    def as_list(self) -> list[dict]:
        return [asdict(s) for s in self.stages.values()]


def _digest(obj: object) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


# --- stage 0: inputs ------------------------------------------------------------------------------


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


# --- stage 1: read → resolve → steps, streaming -----------------------------------------------------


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
            self.texts[self.count + k] = trajs.traj_id[k]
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


def scan_trajectories(inputs: Inputs, spill_dir: Path, reports: Reports) -> Scanned:
    """Read, resolve and expand the trajectory file chunk by chunk (one pass; see :class:`Scanned`)."""
    from syfis.graph import GraphStore

    store = GraphStore(inputs.data.connectivity_dir)
    try:
        return _scan(inputs.trajectories, store, spill_dir, reports, fast=True)
    except LayoutChanged:  # a line-per-record file with an odd record late on: the precise reader
        for name in ("read_trajectories", "resolve_against_graphs", "steps"):
            reports.stages.pop(name, None)
        return _scan(inputs.trajectories, store, spill_dir, reports, fast=False)


def _scan(path: Path, store, spill_dir: Path, reports: Reports, fast: bool) -> Scanned:
    catalog, seen, skipped = GraphCatalog(store), SeenIds(), Counts()
    marks, ids = _KeyMarks(), _IdOrder()
    writer = SpillWriter(spill_dir / "trajectories.arrow")
    records = steps = 0
    chunks = read_chunks(path, fast=fast)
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
    return PhraseIndex.build(CATEGORIES, book.phrases, book.verb_of), files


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


REASON_NO_PHRASES = "category_has_no_phrases"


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


# --- stage 3: the plan of the shards ------------------------------------------------------------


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


# --- stage 4: assembly and shards ----------------------------------------------------------------


def shard_bounds(n: int, num_shards: int, i: int) -> tuple[int, int]:
    """Trajectories [lo, hi) of shard i: contiguous blocks of the sorted trajectories."""
    return i * n // num_shards, (i + 1) * n // num_shards


CHUNK_TRAJECTORIES = 16_384


def assemble_chunk(work: ShardWork, trajs: Trajectories, stats: Counter):
    """The table of the trajectories ``trajs`` (final numbering, id order), updating ``stats``."""
    index = work.numbering.index
    steps = expand(trajs, index)
    category = work.categories.of(steps.move_key)
    sets, phrases = work.sets, work.categories.phrases
    key_rows = sets.keyed.rows_of(steps.set_key)
    code = sets.reason_code[key_rows]
    code = np.where((code == 0) & (phrases.count[category] == 0), len(sets.reason_names) - 1, code)
    keep = np.flatnonzero(code == 0)
    for c, count in enumerate(np.bincount(code, minlength=len(sets.reason_names)).tolist()):
        if c and count:
            stats[f"drop:{sets.reason_names[c]}"] += count
    # Draws only for the rows that are written: "no repeated phrase in a trajectory" is about its rows.
    traj_keys = draws.trajectory_keys(work.seed, work.split, trajs.traj_id, trajs.numbers())
    streams = draws.step_streams(traj_keys[steps.traj[keep]], steps.step[keep])
    kept_verbs = assembly.draw_verbs(
        phrases, category[keep], steps.traj[keep], steps.step[keep], streams, work.negatives
    )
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
    kept = steps.take(keep)
    table = chunk_table(
        work.split, trajs, kept, index, k, kr, category[keep], kept_verbs, negatives, work.dicts,
        work.template,
    )
    stats["steps"] += len(steps)
    stats["rows"] += len(keep)
    stats["trajectories"] += len(trajs)
    stats["trajectories_with_rows"] += int(len(kept) and 1 + np.count_nonzero(np.diff(kept.traj)))
    stats["fallback"] += int(k.fallback[kr].sum())
    stats["anchor_missing"] += int((kept_verbs.anchor < 0).sum())
    stats["hard_negatives"] += int(negatives.hard.sum())
    stats["easy_negatives"] += int((negatives.labels >= 0).sum() - negatives.hard.sum())
    for c, count in enumerate(np.bincount(category[keep], minlength=len(phrases.categories)).tolist()):
        if count:
            stats[f"category:{phrases.categories[c]}"] += count
    for c, count in enumerate(np.bincount(negatives.count, minlength=work.negatives + 1).tolist()):
        if count:
            stats[f"negatives:{c}"] += count
    return table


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


def build_shard(work: ShardWork, i: int, on_chunk=None) -> dict:
    """Write shard i (temp name → completion record → final name) and return its record."""
    split, n = work.split, work.num_shards
    lo, hi = work.bounds(i)
    tmp, final, record_path = (
        work.out.temp_path(split, i, n),
        work.out.shard_path(split, i, n),
        work.out.record_path(split, i, n),
    )
    stats: Counter = Counter()
    cpu = time.process_time()
    with open_writer(tmp, work.fingerprint) as writer:
        for trajs in shard_chunks(work, i):
            write_chunk(writer, assemble_chunk(work, trajs, stats))
            if on_chunk is not None:
                on_chunk(len(trajs))
    record = {
        "file": final.name,
        "index": i,
        "num_shards": n,
        "fingerprint": work.fingerprint,
        "rows": stats["rows"],
        "bytes": tmp.stat().st_size,
        "sha256": sha256_file(tmp),
        "trajectories": [lo, hi],
        "counts": dict(sorted(stats.items())),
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


def summarise(counts: Counter) -> dict:
    """The per-split counts info.json reports, from the summed shard counts."""
    rows, steps = counts["rows"], counts["steps"]
    negatives = {k.split(":", 1)[1]: v for k, v in sorted(counts.items()) if k.startswith("negatives:")}
    neg_total = sum(int(k) * v for k, v in negatives.items())
    return {
        "steps": steps,
        "rows": rows,
        "categories": {k.split(":", 1)[1]: v for k, v in sorted(counts.items()) if k.startswith("category:")},
        "dropped_steps": {k.split(":", 1)[1]: v for k, v in sorted(counts.items()) if k.startswith("drop:")},
        "fallback_rows": counts["fallback"],
        "fallback_rate": counts["fallback"] / rows if rows else 0.0,
        "distinctive_share_of_steps": (rows - counts["fallback"]) / steps if steps else 0.0,
        "anchor_missing": counts["anchor_missing"],
        "rows_by_num_negatives": negatives,
        "negatives_per_row": neg_total / rows if rows else 0.0,
        "hard_negatives": counts["hard_negatives"],
        "easy_negatives": counts["easy_negatives"],
    }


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
        scanned = scan_trajectories(inputs, spill_dir, reports)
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


def run_build(config: BuildConfig, say=print, progress_factory=None) -> dict:
    """Build (or resume) one split into ``config.out``; returns the split's entry of info.json."""
    started = time.perf_counter()
    out = OutputDir(config.out)
    out.meta.mkdir(parents=True, exist_ok=True)
    spill_dir = Path(tempfile.mkdtemp(prefix=".spill-", dir=out.meta))
    try:
        p = prepare(config, spill_dir, say, progress=progress_factory is not None)
        return _finish(p, spill_dir, started, say, progress_factory)
    finally:
        shutil.rmtree(spill_dir, ignore_errors=True)


def _finish(p: Prepared, spill_dir: Path, started: float, say, progress_factory) -> dict:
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
    for i in todo:
        out.temp_path(split, i, n).unlink(missing_ok=True)
    if len(todo) < len(wanted):
        say(f"resuming: {len(wanted) - len(todo)} of {len(wanted)} shards of {split} are already complete")
    with p.reports.timed("plan_shards") as r:
        work = plan_shards(p, todo, spill_dir)
        r.inputs, r.outputs = p.scanned.trajectories, len(todo)
    with p.reports.timed("assemble_and_write") as r:
        records = build_shards(work, todo, config.workers, progress_factory)
    if config.workers > 1 and len(todo) > 1:  # the work ran in the workers, not in this process
        r.cpu_seconds = round(sum(rec["cpu_seconds"] for rec in records), 3)
    for rec in records:
        done[rec["index"]] = rec
    all_records = {i: out.complete_record(split, i, n, p.work.fingerprint) for i in range(n)}
    all_records.update({i: rec for i, rec in done.items() if rec is not None})
    present = [all_records[i] for i in range(n) if all_records[i] is not None]
    counts: Counter = Counter()
    for rec in present:
        counts.update(rec["counts"])
    r.inputs, r.outputs = counts["steps"], counts["rows"]
    r.dropped = {k.split(":", 1)[1]: v for k, v in sorted(counts.items()) if k.startswith("drop:")}
    scanned = p.scanned
    entry = {
        "complete": len(present) == n,
        "num_shards": n,
        "fingerprint": p.work.fingerprint,
        "trajectories_in_file": scanned.records,
        "trajectories": scanned.trajectories,
        "trajectories_with_rows": counts["trajectories_with_rows"],
        "dropped_trajectories": scanned.skipped.sorted_counts(),
        "drop_examples": scanned.skipped.first_examples(),
        **summarise(counts),
        "config": config.to_dict(),
        "detector_id": p.landmarks.detector_id,
        "inputs": p.inputs_record,
        "landmark_detection": p.landmarks.detection,
        "pipeline": p.reports.as_list(),
        "shards": [{k: rec[k] for k in ("file", "rows", "bytes", "sha256")} for rec in present],
        "seconds": round(time.perf_counter() - started, 3),
    }
    with out.locked():
        info = out.read_info()
        info.update(
            {
                "format": INFO_FORMAT,
                "schema_version": SCHEMA_VERSION,
                "columns": {f.name: str(f.type) for f in SCHEMA},
                "packages": package_versions(),
            }
        )
        info.setdefault("splits", {})[split] = entry
        info["rows"] = {s: e.get("rows", 0) for s, e in info["splits"].items()}
        out.write_info(info)
        write_card(out, info)
    return entry
