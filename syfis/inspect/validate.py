"""`syfis inspect --validate`: is a built dataset complete, intact and internally consistent?

Three layers, each reported as :class:`~syfis.errors.Problem` (file, record, what):
1. the folder against ``meta/info.json`` — schema version, every listed shard present and no unlisted or
   temporary file, sha256 and row count of every shard, row totals per split;
2. each shard's column types (:mod:`syfis.inspect.schema`);
3. each row's values — view indices 0–35, known categories, ``step < num_steps``, ``next_viewpoint``
   null exactly at STOP and among the candidates elsewhere, landmark sets that obey docs/design.md §5
   (disjoint, the positive's landmark distinctive unless ``fallback``), negatives that differ from the
   positive and come from the set their kind names, an anchor with the positive's landmark and a
   different verb.
A problem found on many rows is listed for the first few rows, then counted.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from syfis.dataset import READABLE_SCHEMA_VERSIONS, SHARD_TEMPLATE, shard_name
from syfis.errors import Problem
from syfis.hashing import sha256_file
from syfis.inspect.dataset import BuiltDataset, DatasetInfo, ShardFile, ShardRecord, SplitInfo
from syfis.inspect.schema import schema_problems
from syfis.inspect.stats import CATEGORIES, NEGATIVE_KINDS

# Schema versions of `syfis build` output that this validator understands (the format's own list).
SUPPORTED_SCHEMA_VERSIONS = READABLE_SCHEMA_VERSIONS
NUM_VIEWS = 36
DEFAULT_TEMPLATE = "{verb} the {landmark}"  # syfis.builder.columns.DEFAULT_TEMPLATE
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


def _rows(mask) -> list[int]:
    import numpy as np

    return np.flatnonzero(mask).tolist()


def verb_of_sentence(template: str, sentence: str, landmark: str) -> str | None:
    """The verb that ``template`` filled in to make ``sentence`` with ``landmark``; None if it cannot have.

    Fixing the landmark first makes this exact even when verbs and landmarks are both several words.
    """
    pre, _, post = template.replace("{landmark}", landmark).partition("{verb}")
    if len(sentence) <= len(pre) + len(post) or not (sentence.startswith(pre) and sentence.endswith(post)):
        return None
    return sentence[len(pre) : len(sentence) - len(post)]


def check_rows(
    table, split: str | None, template: str | None = DEFAULT_TEMPLATE, max_negatives: int | None = None
) -> Iterable[tuple[str, list[int]]]:
    """(what is wrong, row numbers) for every value check that some rows fail. Pure over the table."""
    import numpy as np
    import pyarrow.compute as pc

    n = table.num_rows
    col = table.column

    def np_of(name, fill=None):
        values = col(name)
        if fill is not None:
            values = values.fill_null(fill)
        return values.to_numpy(zero_copy_only=False) if n else np.zeros(0)

    if split is not None:
        yield f"split column is not {split!r} (the shard's split)", _rows(np_of("split", "") != split)

    for name in ("agent_view", "target_view"):
        values = col(name)
        bad = values.is_null().to_numpy(zero_copy_only=False)
        v = np_of(name, -1)
        yield f"{name} is not a view index 0–{NUM_VIEWS - 1}", _rows(bad | (v < 0) | (v >= NUM_VIEWS))
    views = col("candidate_views").combine_chunks()
    flat_views = pc.list_flatten(views).fill_null(-1).to_numpy(zero_copy_only=False)
    parents = pc.list_parent_indices(views).to_numpy()
    yield (
        f"candidate_views holds a view index outside 0–{NUM_VIEWS - 1}",
        _rows(np.bincount(parents[(flat_views < 0) | (flat_views >= NUM_VIEWS)], minlength=n) > 0),
    )

    category = np_of("category", "")
    yield f"category is not one of {', '.join(CATEGORIES)}", _rows(~np.isin(category, CATEGORIES))

    step, num_steps = np_of("step", -1), np_of("num_steps", -1)
    yield "step is outside 0…num_steps−1", _rows((step < 0) | (step >= num_steps))
    is_stop = category == "STOP"
    no_next = col("next_viewpoint").is_null().to_numpy(zero_copy_only=False)
    yield "next_viewpoint is null on a move that is not STOP", _rows(no_next & ~is_stop)
    yield "next_viewpoint is set on a STOP step", _rows(~no_next & is_stop)
    yield "STOP is not the last step of its trajectory", _rows(is_stop & (step != num_steps - 1))
    yield "the last step of a trajectory is not STOP", _rows(~is_stop & (step == num_steps - 1))

    # A STOP step has no move, so its geometry may be null; every move has one, within range.
    for name, limit in (("rel_heading_deg", 180), ("elevation_deg", 90)):
        values = np_of(name, np.nan).astype(np.float64)
        missing = np.isnan(values)
        yield f"{name} is null on a move", _rows(missing & ~is_stop)
        yield (
            f"{name} is outside [-{limit}, {limit}]",
            _rows(~missing & ((values < -limit) | (values > limit))),
        )

    cand_len = (
        pc.list_value_length(col("candidates").combine_chunks()).fill_null(0).to_numpy(zero_copy_only=False)
    )
    view_len = pc.list_value_length(views).fill_null(0).to_numpy(zero_copy_only=False)
    yield "candidates and candidate_views differ in length", _rows(cand_len != view_len)

    dup = table.select(["traj_id", "step"]).group_by(["traj_id", "step"]).aggregate([("step", "count")])
    repeated = dup.filter(pc.greater(dup.column("step_count"), 1))
    if repeated.num_rows:
        keys = set(
            zip(repeated.column("traj_id").to_pylist(), repeated.column("step").to_pylist(), strict=True)
        )
        pairs = zip(col("traj_id").to_pylist(), col("step").to_pylist(), strict=True)
        yield "(traj_id, step) appears more than once", [i for i, k in enumerate(pairs) if k in keys]

    # Row-wise set logic in one Python pass: cheap next to reading the shard; reads like docs/design.md §5.
    template = template if template and "{verb}" in template else None
    names = [
        "category",
        "verb",
        "landmark",
        "positive",
        "anchor",
        "negatives",
        "distinctive",
        "hard",
        "easy",
        "fallback",
        "next_viewpoint",
        "candidates",
        "candidate_views",
        "target_view",
        "target_scores",
    ]
    optional = [name for name in ("target_labels", "num_negatives") if name in table.column_names]
    data = {name: col(name).to_pylist() for name in names + optional}
    target_labels = data.get("target_labels")
    num_negatives = data.get("num_negatives")
    found: dict[str, list[int]] = {}

    def flag(what: str, row: int) -> None:
        found.setdefault(what, []).append(row)

    for r in range(n):
        landmark, positive, anchor, verb = (
            data["landmark"][r],
            data["positive"][r],
            data["anchor"][r],
            data["verb"][r],
        )
        distinctive, hard, easy = (data[k][r] or [] for k in ("distinctive", "hard", "easy"))
        negatives = data["negatives"][r] or []
        if not landmark:
            flag("landmark is empty", r)
        if not verb:
            flag("verb is empty", r)
        if not positive:
            flag("positive is empty", r)
        elif template and landmark and verb and positive != template.format(verb=verb, landmark=landmark):
            flag(f"positive is not the template {template!r} of the row's verb and landmark", r)
        if anchor is not None:
            if anchor == positive:
                flag("anchor equals the positive (it needs a different verb)", r)
            elif template and landmark:
                anchor_verb = verb_of_sentence(template, anchor, landmark)
                if anchor_verb is None:
                    flag("anchor does not use the positive's landmark", r)
                elif anchor_verb == verb:
                    flag("anchor has the positive's verb", r)
            elif landmark and landmark not in anchor:
                flag("anchor does not use the positive's landmark", r)
        if set(distinctive) & set(hard) or set(distinctive) & set(easy) or set(hard) & set(easy):
            flag("distinctive, hard and easy landmark sets overlap", r)
        if data["fallback"][r]:
            if distinctive:
                flag("fallback is true but the step has distinctive landmarks", r)
        elif not distinctive:
            flag("no distinctive landmark and fallback is false", r)
        elif landmark != distinctive[0]:
            flag("landmark is not the best-ranked distinctive landmark", r)
        if max_negatives is not None and len(negatives) > max_negatives:
            flag(f"more than {max_negatives} negatives", r)
        texts = []
        for neg in negatives:
            text, neg_landmark, kind = neg.get("text"), neg.get("landmark"), neg.get("kind")
            texts.append(text)
            if not text:
                flag("a negative has empty text", r)
            elif text == positive:
                flag("a negative equals the positive", r)
            elif anchor is not None and text == anchor:
                flag("a negative equals the anchor", r)
            if neg_landmark == landmark:
                flag("a negative uses the positive's landmark", r)
            if kind not in NEGATIVE_KINDS:
                flag(f"a negative's kind {kind!r} is not one of {', '.join(NEGATIVE_KINDS)}", r)
            elif neg_landmark not in (hard if kind == "hard" else easy):
                flag(f"a {kind} negative's landmark is not in the step's {kind} set", r)
        if len(set(texts)) != len(texts):
            flag("two negatives have the same text", r)
        next_vp = data["next_viewpoint"][r]
        if next_vp is not None:
            candidates = data["candidates"][r] or []
            if next_vp not in candidates:
                flag("next_viewpoint is not among the candidates", r)
            else:
                cand_views = data["candidate_views"][r] or []
                k = candidates.index(next_vp)
                if k < len(cand_views) and cand_views[k] != data["target_view"][r]:
                    flag("target_view is not the next viewpoint's candidate view", r)
        if num_negatives is not None and num_negatives[r] != len(negatives):
            flag("num_negatives differs from the number of negatives stored", r)
        scores = data["target_scores"][r] or []
        if target_labels is not None:
            labels = target_labels[r] or []
            if len(labels) != len(scores):
                flag("target_labels and target_scores differ in length", r)
            if landmark and landmark not in labels:
                flag("landmark is not among the target view's labels", r)
            if set(distinctive) | set(hard) != set(labels):
                flag("distinctive ∪ hard is not the target view's labels (T)", r)
            elif list(distinctive) != [x for x in labels if x in set(distinctive)]:
                flag("distinctive landmarks are not in the target view's rank order", r)
        if any(s is None or not (0.0 <= s <= 1.0) for s in scores):
            flag("target_scores holds a value outside [0, 1]", r)
        if any(a < b for a, b in zip(scores, scores[1:], strict=False)):
            flag("target_scores are not in rank order (descending)", r)
    yield from found.items()
