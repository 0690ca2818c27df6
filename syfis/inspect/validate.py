"""`syfis inspect --validate`: is a built dataset complete, intact and internally consistent?

Three layers, each reported as :class:`~syfis.errors.Problem` (file, record, what):
1. the folder against ``meta/info.json`` (here) — schema version, every listed shard present and no
   unlisted or temporary file, sha256 and row count of every shard, row totals per split;
2. each shard's column types (:mod:`syfis.inspect.schema`);
3. each row's values (:mod:`syfis.inspect.rows`) — view indices 0–35, known categories,
   ``step < num_steps``, ``next_viewpoint`` null exactly at STOP and among the candidates elsewhere,
   landmark sets that obey docs/design.md §5, negatives from the set their kind names, an anchor with the
   positive's landmark and a different verb.
A problem found on many rows is listed for the first few rows, then counted.
"""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from syfis.dataset import DEFAULT_TEMPLATE, READABLE_SCHEMA_VERSIONS, SHARD_TEMPLATE, shard_name
from syfis.errors import Problem
from syfis.inspect.dataset import BuiltDataset, DatasetInfo, ShardFile, ShardRecord, SplitInfo
from syfis.inspect.rows import check_rows
from syfis.inspect.schema import schema_problems
from syfis.io.hashing import sha256_file

# Schema versions of `syfis build` output that this validator understands (the format's own list).
SUPPORTED_SCHEMA_VERSIONS = READABLE_SCHEMA_VERSIONS
REBUILD_HINT = "rerun `syfis build` with the same --out; complete shards are kept, damaged ones rebuilt"


@dataclass
class Report:
    """Problems found, plus what was checked (for the closing line)."""

    problems: list[Problem] = field(default_factory=list)
    shards_checked: int = 0
    rows_checked: int = 0

    @property
    def ok(self) -> bool:
        return not self.problems


def validate_dataset(dataset: BuiltDataset, max_rows_per_problem: int = 5) -> Report:
    """Every problem of ``dataset``; an empty report means it is complete and consistent."""
    report = Report()
    info_file = str(dataset.info_path)
    info: DatasetInfo | None
    try:
        info = dataset.read_info()
    except Exception as e:  # a DataError that names the file; keep checking what is on disk
        report.problems.append(getattr(e, "problem", Problem(info_file, "", str(e))))
        info = None
    if info is not None:
        _check_info(info, info_file, report)

    on_disk = dataset.shard_files()
    for stray in dataset.stray_files():
        what = (
            "temporary file left by an interrupted or running build"
            if _looks_temporary(stray)
            else f"unexpected file (not named {SHARD_TEMPLATE})"
        )
        report.problems.append(Problem(str(stray), "", what, "delete it, or rerun `syfis build` to finish"))
    _check_shard_naming(on_disk, dataset, report)

    listed = {s.file: s for s in info.shards} if info is not None else {}
    disk_names = {s.name for s in on_disk}
    for name, record in sorted(listed.items()):
        if name not in disk_names:
            report.problems.append(
                Problem(
                    str(dataset.data_dir / name),
                    "",
                    f"missing shard listed in meta/info.json ({record.rows} rows)",
                    REBUILD_HINT,
                )
            )
    for shard in on_disk:
        if info is not None and shard.name not in listed:
            report.problems.append(
                Problem(
                    str(shard.path),
                    "",
                    "shard is not listed in meta/info.json",
                    "a stray file from another build? delete it or rebuild",
                )
            )

    tallies: dict[str, Tally] = {}
    for shard in on_disk:
        split_info = info.splits.get(shard.split) if info is not None else None
        template, max_negatives = _config_expectations(split_info)
        declared = info.columns if info is not None else {}
        tally = _check_shard(
            shard, listed.get(shard.name), template, max_negatives, declared, max_rows_per_problem, report
        )
        if tally is not None:
            tallies.setdefault(shard.split, Tally()).add(tally)
    if info is not None:
        _check_split_counts(info, info_file, tallies, report)
    return report


@dataclass
class Tally:
    """Counts over a split's readable shards, to compare with what ``meta/info.json`` recorded."""

    rows: int = 0
    categories: Counter = field(default_factory=Counter)
    num_negatives: Counter = field(default_factory=Counter)
    counts: Counter = field(default_factory=Counter)  # the ROW_COUNT_KEYS of info.json

    def add(self, other: Tally) -> None:
        self.rows += other.rows
        self.categories.update(other.categories)
        self.num_negatives.update(other.num_negatives)
        self.counts.update(other.counts)


def _tally(table) -> Tally:
    import pyarrow.compute as pc

    negatives = table.column("negatives").combine_chunks()
    lengths = pc.list_value_length(negatives).fill_null(0).to_pylist()
    kinds = Counter(pc.struct_field(pc.list_flatten(negatives), "kind").to_pylist())
    counts = Counter(
        {
            "fallback_rows": sum(1 for f in table.column("fallback").to_pylist() if f),
            "anchor_missing": table.column("anchor").null_count,
            "hard_negatives": kinds.get("hard", 0),
            "easy_negatives": kinds.get("easy", 0),
        }
    )
    return Tally(
        rows=table.num_rows,
        categories=Counter(table.column("category").to_pylist()),
        num_negatives=Counter(str(k) for k in lengths),
        counts=counts,
    )


def _check_split_counts(info: DatasetInfo, file: str, tallies: dict[str, Tally], report: Report) -> None:
    for split, entry in sorted(info.splits.items()):
        tally = tallies.get(split, Tally())
        where = f"split {split}"
        if entry.rows is not None and tally.rows != entry.rows:
            report.problems.append(
                Problem(
                    file,
                    where,
                    f"meta/info.json counts {entry.rows} rows, the readable shards hold {tally.rows}",
                    REBUILD_HINT,
                )
            )
            continue  # the finer counts below would only repeat the difference
        if entry.categories and dict(tally.categories) != {k: v for k, v in entry.categories.items() if v}:
            report.problems.append(
                Problem(
                    file,
                    where,
                    f"category counts {dict(sorted(entry.categories.items()))} "
                    f"differ from the rows' {dict(sorted(tally.categories.items()))}",
                    REBUILD_HINT,
                )
            )
        for key, recorded_count in sorted(entry.row_counts.items()):
            if tally.counts[key] != recorded_count:
                report.problems.append(
                    Problem(
                        file,
                        where,
                        f"meta/info.json counts {key} = {recorded_count}, the rows give {tally.counts[key]}",
                        REBUILD_HINT,
                    )
                )
        recorded = {k: v for k, v in entry.rows_by_num_negatives.items() if v}
        if recorded and dict(tally.num_negatives) != recorded:
            report.problems.append(
                Problem(
                    file,
                    where,
                    f"rows by number of negatives {recorded} differ from the "
                    f"rows' {dict(sorted(tally.num_negatives.items()))}",
                    REBUILD_HINT,
                )
            )
    for split in sorted(set(tallies) - set(info.splits)):
        report.problems.append(
            Problem(file, f"split {split}", "split has shards but no entry in meta/info.json", REBUILD_HINT)
        )


def _looks_temporary(path: Path) -> bool:
    name = path.name
    return name.startswith(".") or any(
        tag in name for tag in (".tmp", ".partial", ".part", "~", ".inprogress")
    )


def _check_info(info: DatasetInfo, file: str, report: Report) -> None:
    if info.schema_version is None:
        report.problems.append(
            Problem(file, "schema_version", "no schema version", "rebuild with `syfis build`")
        )
    elif str(info.schema_version) not in SUPPORTED_SCHEMA_VERSIONS:
        report.problems.append(
            Problem(
                file,
                "schema_version",
                f"schema version {info.schema_version!r} is not "
                f"one this syfis reads ({', '.join(SUPPORTED_SCHEMA_VERSIONS)})",
                "rebuild with this syfis, or use the syfis that built it",
            )
        )
    if not info.splits:
        report.problems.append(
            Problem(
                file,
                "splits",
                "meta/info.json describes no split",
                "rerun `syfis build`; it records every split and shard it writes",
            )
        )
    for name, split in sorted(info.splits.items()):
        where = f"split {name}"
        if split.rows is None:
            report.problems.append(Problem(file, where, "no row count", "rerun `syfis build`"))
        if split.complete is False or (
            split.num_shards is not None and len(split.shards) != split.num_shards
        ):
            report.problems.append(
                Problem(
                    file,
                    where,
                    f"incomplete build: {len(split.shards)} of {split.num_shards} shards recorded",
                    "rerun the same `syfis build` (it resumes), or build the missing "
                    "--shard-index runs into this --out",
                )
            )
        for shard in split.shards:
            if shard.sha256 is None or shard.rows is None:
                report.problems.append(
                    Problem(
                        file,
                        f"{where} shard {shard.file}",
                        "shard entry lacks its sha256 or rows",
                        "rerun `syfis build`",
                    )
                )


def _check_shard_naming(on_disk: list[ShardFile], dataset: BuiltDataset, report: Report) -> None:
    """Within a split, all shards say the same ``-of-N`` and indices 0…N−1 are all present."""
    by_split: dict[str, list[ShardFile]] = {}
    for shard in on_disk:
        by_split.setdefault(shard.split, []).append(shard)
    for split, shards in sorted(by_split.items()):
        counts = sorted({s.count for s in shards})
        if len(counts) > 1:
            report.problems.append(
                Problem(
                    str(dataset.data_dir),
                    f"split {split}",
                    f"shards of two builds are mixed (-of- counts {counts})",
                    "delete data/ and rebuild",
                )
            )
            continue
        have = {s.index for s in shards}
        for index in range(counts[0]):
            if index not in have:
                name = shard_name(split, index, counts[0])
                report.problems.append(
                    Problem(
                        str(dataset.data_dir / name),
                        "",
                        f"missing shard: the split has {counts[0]} shards and this one is absent",
                        REBUILD_HINT,
                    )
                )
        for s in shards:
            if s.index >= s.count:
                report.problems.append(
                    Problem(
                        str(s.path),
                        "",
                        f"shard index {s.index} ≥ shard count {s.count}",
                        "delete it and rebuild",
                    )
                )


def _config_expectations(split: SplitInfo | None) -> tuple[str, int | None]:
    """The template the build filled and the negatives per row it was asked for (BuildConfig keys)."""
    if split is None:
        return DEFAULT_TEMPLATE, None
    template = split.config.get("template")
    negatives = split.config.get("negatives")
    return (
        template if isinstance(template, str) and "{landmark}" in template else DEFAULT_TEMPLATE,
        negatives if isinstance(negatives, int) and not isinstance(negatives, bool) else None,
    )


def _type_text(t) -> str:
    """An Arrow type as text, without list element names (Parquet turns ``item`` into ``element``)."""
    return re.sub(r"list<\w+: ", "list<", str(t))


def _check_shard(
    shard: ShardFile,
    record: ShardRecord | None,
    template: str,
    max_negatives: int | None,
    declared: dict[str, str],
    max_rows: int,
    report: Report,
) -> Tally | None:
    """Checksum, readability, row count, types and values of one shard; its counts when readable."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    file = str(shard.path)
    report.shards_checked += 1
    if record is not None and record.sha256 and sha256_file(shard.path) != record.sha256:
        report.problems.append(
            Problem(
                file,
                "",
                "sha256 differs from meta/info.json: the shard was changed or damaged after the build",
                REBUILD_HINT,
            )
        )
    try:
        table = pq.ParquetFile(shard.path).read()
    except (OSError, pa.ArrowException) as e:
        report.problems.append(
            Problem(file, "", f"unreadable Parquet (truncated or corrupt): {e}", REBUILD_HINT)
        )
        return None
    if record is not None and record.rows is not None and table.num_rows != record.rows:
        report.problems.append(
            Problem(file, "", f"holds {table.num_rows} rows, meta/info.json says {record.rows}", REBUILD_HINT)
        )
    typing = [what for _column, what in schema_problems(table.schema)]
    for name, recorded in sorted(declared.items()):
        if name in table.schema.names and _type_text(table.schema.field(name).type) != _type_text(recorded):
            typing.append(
                f"column {name!r} has type {table.schema.field(name).type}, meta/info.json "
                f"declares {recorded}"
            )
    for what in typing:
        report.problems.append(Problem(file, "schema", what, "rebuild with this syfis"))
    if typing:
        return None
    report.rows_checked += table.num_rows
    for what, rows in check_rows(table, shard.split, template, max_negatives):
        report.problems.extend(_row_problems(file, table, what, rows, max_rows))
    return _tally(table)


def _row_problems(file: str, table, what: str, rows, max_rows: int) -> list[Problem]:
    rows = list(rows)
    if not rows:
        return []
    traj = table.column("traj_id")
    step = table.column("step")
    out = [
        Problem(file, f"row {r} (traj_id {traj[r].as_py()}, step {step[r].as_py()})", what)
        for r in rows[:max_rows]
    ]
    if len(rows) > max_rows:
        out.append(
            Problem(file, f"rows {rows[max_rows]}…{rows[-1]}", f"{len(rows) - max_rows} more rows: {what}")
        )
    return out
