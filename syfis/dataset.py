"""The one definition of a SyFiS dataset folder: layout, shard names, schema, ``meta/info.json``.

```
OUT/data/{split}-{i:05d}-of-{n:05d}.parquet      rows (zstd), Arrow schema :data:`SCHEMA`
OUT/meta/shards/{split}-{i:05d}-of-{n:05d}.json  a shard's completion record: fingerprint, rows, sha256
OUT/meta/info.json                               :class:`DatasetInfo`: schema, a :class:`SplitEntry` per split
OUT/meta/.lock, .build-*.lock                    info.json updates; the build writing a split (or shard)
OUT/README.md                                    dataset card (no paths)
```

The writer (:mod:`syfis.builder.output`), ``syfis inspect``, the translator's reader and the CLI all
import this module; nothing else knows a path template, parses a shard name or reads an info.json key
(``tests/test_dataset.py`` greps the package for other parsers).

Reading is lenient on purpose: a key of the wrong type reads as ``None``/empty rather than raising, so
that ``syfis inspect --validate`` can report every problem of a damaged folder. What *is* refused with a
clear error is a folder of another format generation (:meth:`DatasetInfo.check_readable`).

Paths recorded in info.json (inputs, config) are portable (:func:`portable_path`): relative to the
dataset when they lie inside it, ``~/…`` when under the builder's home directory, absolute otherwise.
The card (README.md) never holds a path — only counts and the licence — so it can be shared as is.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import pyarrow as pa

from syfis.errors import DataError

# --- the layout ----------------------------------------------------------------------------------

DATA_DIR = "data"
META_DIR = "meta"
RECORDS_DIR = f"{META_DIR}/shards"
INFO_PATH = f"{META_DIR}/info.json"
LOCK_PATH = f"{META_DIR}/.lock"
CARD_PATH = "README.md"

# --- the rows ------------------------------------------------------------------------------------

SCHEMA_VERSION = "syfis.dataset/1"
# Schema versions of the rows this syfis reads (the row columns; independent of info.json's format).
READABLE_SCHEMA_VERSIONS = (SCHEMA_VERSION,)
# info.json's own layout. /2 = /1 plus portable paths and a per-process lock; both read the same way.
INFO_FORMAT = "syfis.info/2"
READABLE_INFO_FORMATS = ("syfis.info/1", INFO_FORMAT)

# The sub-instruction a row's positive, anchor and negatives are made with when the build names none
# (BuildConfig.template): {verb} is the motion indicator with its spatial indicator ("turn left towards");
# the landmark labels are bare common nouns, so the article belongs here (syfis.motion.phrasing).
# ``syfis inspect --validate`` checks the rows against it when info.json records no template.
DEFAULT_TEMPLATE = "{verb} the {landmark}"

NEGATIVE_TYPE = pa.struct([("text", pa.string()), ("landmark", pa.string()), ("kind", pa.string())])

SCHEMA = pa.schema(
    [
        ("split", pa.string()),
        ("scan", pa.string()),
        ("path_id", pa.string()),
        ("traj_id", pa.string()),
        ("step", pa.int16()),
        ("num_steps", pa.int16()),
        ("viewpoint", pa.string()),
        ("next_viewpoint", pa.string()),
        ("agent_view", pa.int8()),
        ("target_view", pa.int8()),
        ("rel_heading_deg", pa.float32()),
        ("elevation_deg", pa.float32()),
        ("category", pa.string()),
        ("verb", pa.string()),
        ("landmark", pa.string()),
        ("positive", pa.string()),
        ("anchor", pa.string()),
        ("negatives", pa.list_(NEGATIVE_TYPE)),
        ("num_negatives", pa.int8()),
        ("distinctive", pa.list_(pa.string())),
        ("hard", pa.list_(pa.string())),
        ("easy", pa.list_(pa.string())),
        ("target_labels", pa.list_(pa.string())),
        ("target_scores", pa.list_(pa.float32())),
        ("fallback", pa.bool_()),
        ("candidates", pa.list_(pa.string())),
        ("candidate_views", pa.list_(pa.int8())),
        ("instructions", pa.list_(pa.string())),
    ]
)
# Builds of `--landmark-rule default` add one last column: the tier the row's landmark came from
# (docs/build.md "Landmark tiers"); the paper's rule writes SCHEMA as it was, byte for byte.
TIER_COLUMN = "tier"
SCHEMA_WITH_TIER = SCHEMA.append(pa.field(TIER_COLUMN, pa.string()))

# --- shard names ---------------------------------------------------------------------------------

SHARD_TEMPLATE = "{split}-{i:05d}-of-{n:05d}.parquet"  # as messages and docs spell it
_SHARD_NAME = re.compile(r"^(?P<split>.+)-(?P<index>\d{5})-of-(?P<count>\d{5})\.parquet$")


@dataclass(frozen=True)
class ShardName:
    """``{split}-{index:05d}-of-{count:05d}.parquet``."""

    split: str
    index: int
    count: int

    @property
    def file(self) -> str:
        return f"{self.split}-{self.index:05d}-of-{self.count:05d}.parquet"

    @property
    def record_file(self) -> str:
        """The name of its completion record under ``meta/shards/``."""
        return self.file[: -len(".parquet")] + ".json"


def shard_name(split: str, i: int, n: int) -> str:
    return ShardName(split, i, n).file


def parse_shard_name(name: str) -> ShardName | None:
    """The parts of a complete shard's file name; None for anything else (temporaries, strays)."""
    m = _SHARD_NAME.match(name)
    return None if m is None else ShardName(m["split"], int(m["index"]), int(m["count"]))


def shard_glob(split: str) -> str:
    """A glob for the shard files of ``split`` (the dataset card's ``data_files`` use it too)."""
    return f"{split}-[0-9][0-9][0-9][0-9][0-9]-of-[0-9][0-9][0-9][0-9][0-9].parquet"


def shards_on_disk(root: str | Path) -> list[tuple[Path, ShardName]]:
    """Complete-named shard files under ``root/data``, sorted by (split, index)."""
    folder = Path(root) / DATA_DIR
    found = []
    for path in folder.iterdir() if folder.is_dir() else ():
        parsed = parse_shard_name(path.name)
        if parsed is not None and path.is_file():
            found.append((path, parsed))
    return sorted(found, key=lambda item: (item[1].split, item[1].index))


# --- portable paths ------------------------------------------------------------------------------


def portable_path(path: str | Path, root: str | Path) -> str:
    """How info.json records ``path`` (resolved now, at build time): relative to the dataset ``root``
    when inside it, ``~/…`` under the home directory (no user name in a shared dataset), else absolute."""
    resolved = Path(path).expanduser().resolve()
    root = Path(root).expanduser().resolve()
    if resolved == root or root in resolved.parents:
        return resolved.relative_to(root).as_posix() or "."
    home = Path.home().resolve()
    if home != Path("/") and (resolved == home or home in resolved.parents):
        return "~/" + resolved.relative_to(home).as_posix()
    return resolved.as_posix()


def recorded_path(value: object, root: str | Path) -> Path | None:
    """The path a :func:`portable_path` value names, seen from the dataset ``root``; None if not a path.

    Older builds stored paths as given on the command line (relative to the builder's current
    directory); those read relative to the dataset too, which is right whenever the dataset was
    built from the folder that holds it (the README's workflow) and otherwise simply not found.
    """
    if not isinstance(value, str) or not value:
        return None
    path = Path(value)
    if value.startswith("~"):
        return path.expanduser()
    return path if path.is_absolute() else Path(root) / path


# --- info.json -----------------------------------------------------------------------------------


def _int(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def _float(value: Any) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def _counts(value: Any) -> dict[str, int]:
    if not isinstance(value, dict):
        return {}
    return {str(k): v for k, v in value.items() if _int(v) is not None}


def _dict(value: Any) -> dict:
    return value if isinstance(value, dict) else {}


def _list(value: Any) -> list:
    return value if isinstance(value, list) else []


@dataclass
class ShardCounts:
    """What one shard (or a whole split, summed) counted while assembling its rows."""

    steps: int = 0
    rows: int = 0
    trajectories: int = 0
    trajectories_with_rows: int = 0
    fallback: int = 0
    anchor_missing: int = 0
    # positives, anchors and negatives whose phrase came from a fallback list: no phrase of the category
    # (for an anchor: of another verb) fits the landmark (syfis.builder.fit), so an object-safe one or any
    phrase_fallback: int = 0
    hard_negatives: int = 0
    easy_negatives: int = 0
    dropped_steps: dict[str, int] = field(default_factory=dict)  # reason -> steps
    categories: dict[str, int] = field(default_factory=dict)  # category -> rows
    rows_by_num_negatives: dict[str, int] = field(default_factory=dict)  # "k" -> rows with k negatives
    # --landmark-rule default: rows per landmark tier, motion-only rows per reason (empty under paper)
    tiers: dict[str, int] = field(default_factory=dict)
    motion_only_reasons: dict[str, int] = field(default_factory=dict)

    def add(self, other: ShardCounts) -> None:
        for f in fields(self):
            mine, theirs = getattr(self, f.name), getattr(other, f.name)
            if isinstance(mine, dict):
                for k, v in theirs.items():
                    mine[k] = mine.get(k, 0) + v
            else:
                setattr(self, f.name, mine + theirs)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            out[f.name] = dict(sorted(value.items(), key=_count_key)) if isinstance(value, dict) else value
        return out

    @classmethod
    def from_dict(cls, raw: Any) -> ShardCounts | None:
        """None when ``raw`` is not a counts object of this format (e.g. a record of an older build)."""
        if not isinstance(raw, dict):
            return None
        values: dict[str, Any] = {}
        for f in fields(cls):
            if f.name not in raw:
                return None
            value = raw[f.name]
            if f.type == "int" or f.type is int:
                if _int(value) is None:
                    return None
                values[f.name] = value
            else:
                if not isinstance(value, dict):
                    return None
                values[f.name] = _counts(value)
        return cls(**values)


def _count_key(item: tuple[str, int]) -> tuple[int, str]:
    # "10" after "9" for rows_by_num_negatives; names alphabetically
    key = item[0]
    return (int(key), "") if key.isdigit() else (1 << 30, key)


@dataclass(frozen=True)
class ShardRecord:
    """What ``meta/info.json`` lists about one shard."""

    file: str
    split: str
    rows: int | None
    sha256: str | None
    bytes: int | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"file": self.file, "rows": self.rows, "bytes": self.bytes, "sha256": self.sha256}


# Per-split counts of `syfis build` that the rows can confirm (besides rows, categories, fallback).
ROW_COUNT_KEYS = ("fallback_rows", "anchor_missing", "hard_negatives", "easy_negatives")


@dataclass
class SplitEntry:
    """``info["splits"][split]``: one split's build — state, counts, config, inputs and shards."""

    name: str
    complete: bool | None = None
    num_shards: int | None = None
    fingerprint: str | None = None
    trajectories_in_file: int | None = None
    trajectories: int | None = None
    trajectories_with_rows: int | None = None
    dropped_trajectories: dict[str, int] = field(default_factory=dict)
    drop_examples: dict[str, Any] = field(default_factory=dict)
    steps: int | None = None
    rows: int | None = None
    categories: dict[str, int] = field(default_factory=dict)
    dropped_steps: dict[str, int] = field(default_factory=dict)
    fallback_rows: int | None = None
    fallback_rate: float | None = None
    distinctive_share_of_steps: float | None = None
    anchor_missing: int | None = None
    phrase_fallback: int | None = None
    rows_by_num_negatives: dict[str, int] = field(default_factory=dict)
    negatives_per_row: float | None = None
    hard_negatives: int | None = None
    easy_negatives: int | None = None
    tiers: dict[str, int] = field(default_factory=dict)  # landmark tier -> rows (--landmark-rule default)
    motion_only_reasons: dict[str, int] = field(default_factory=dict)
    landmark_selection: dict[str, Any] = field(default_factory=dict)  # rule, stairs threshold, vocabularies
    config: dict[str, Any] = field(default_factory=dict)  # the resolved build config
    detector_id: Any = None
    inputs: dict[str, Any] = field(default_factory=dict)  # checksums + portable paths
    landmark_detection: dict[str, Any] = field(default_factory=dict)
    pipeline: list[dict[str, Any]] = field(default_factory=list)  # one report per stage
    shards: list[ShardRecord] = field(default_factory=list)
    seconds: float | None = None

    @classmethod
    def from_counts(cls, name: str, counts: ShardCounts, **other: Any) -> SplitEntry:
        """The counted fields of a split from its summed shard counts; the rest from ``other``."""
        rows, steps = counts.rows, counts.steps
        negatives = sum(int(k) * v for k, v in counts.rows_by_num_negatives.items())
        return cls(
            name=name,
            trajectories_with_rows=counts.trajectories_with_rows,
            steps=steps,
            rows=rows,
            categories=dict(sorted(counts.categories.items())),
            dropped_steps=dict(sorted(counts.dropped_steps.items())),
            fallback_rows=counts.fallback,
            fallback_rate=counts.fallback / rows if rows else 0.0,
            distinctive_share_of_steps=(rows - counts.fallback) / steps if steps else 0.0,
            anchor_missing=counts.anchor_missing,
            phrase_fallback=counts.phrase_fallback,
            rows_by_num_negatives=dict(sorted(counts.rows_by_num_negatives.items(), key=_count_key)),
            negatives_per_row=negatives / rows if rows else 0.0,
            hard_negatives=counts.hard_negatives,
            easy_negatives=counts.easy_negatives,
            tiers=dict(sorted(counts.tiers.items())),
            motion_only_reasons=dict(sorted(counts.motion_only_reasons.items())),
            **other,
        )

    @property
    def row_counts(self) -> dict[str, int]:
        """The counts of :data:`ROW_COUNT_KEYS` that the entry holds (validate re-counts them)."""
        return {k: getattr(self, k) for k in ROW_COUNT_KEYS if getattr(self, k) is not None}

    @property
    def sample_world(self) -> bool:
        return self.inputs.get("sample_world") is True

    def input_path(self, key: str, root: str | Path) -> Path | None:
        """A path the build recorded — ``inputs[key]["file"]`` or ``inputs[key]`` or ``config[key]``."""
        value = self.inputs.get(key)
        if isinstance(value, dict):
            value = value.get("file")
        if value is None:
            value = self.config.get(key)
        return recorded_path(value, root)

    @classmethod
    def from_dict(cls, name: str, raw: Any) -> SplitEntry:
        raw = _dict(raw)
        entry = cls(name=name)
        for f in fields(cls):
            if f.name in ("name", "shards") or f.name not in raw:
                continue
            value = raw[f.name]
            kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
            if kind == "int | None":
                value = _int(value)
            elif kind == "float | None":
                value = _float(value)
            elif kind == "bool | None":
                value = value if isinstance(value, bool) else None
            elif kind == "str | None":
                value = value if isinstance(value, str) else None
            elif kind == "dict[str, int]":
                value = _counts(value)
            elif kind.startswith("dict"):
                value = _dict(value)
            elif kind.startswith("list"):
                value = _list(value)
            setattr(entry, f.name, value)
        for shard in _list(raw.get("shards")):
            shard = shard if isinstance(shard, dict) else {"file": str(shard)}
            sha = shard.get("sha256")
            entry.shards.append(
                ShardRecord(
                    Path(str(shard.get("file", ""))).name,
                    name,
                    _int(shard.get("rows")),
                    sha if isinstance(sha, str) else None,
                    _int(shard.get("bytes")),
                )
            )
        return entry

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in fields(self):
            if f.name == "name":
                continue
            value = getattr(self, f.name)
            out[f.name] = [s.to_dict() for s in value] if f.name == "shards" else value
        return out


@dataclass
class DatasetInfo:
    """``meta/info.json``: format, schema version and column types, packages, and one entry per split."""

    format: str | None = INFO_FORMAT
    schema_version: str | None = SCHEMA_VERSION
    columns: dict[str, str] = field(default_factory=lambda: {f.name: str(f.type) for f in SCHEMA_WITH_TIER})
    packages: dict[str, Any] = field(default_factory=dict)
    splits: dict[str, SplitEntry] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, raw: Any, file: str | Path) -> DatasetInfo:
        if not isinstance(raw, dict):
            raise DataError(file, "", "meta/info.json is not a JSON object", "rebuild with `syfis build`")
        version = raw.get("schema_version")
        return cls(
            format=raw.get("format") if isinstance(raw.get("format"), str) else None,
            schema_version=None if version is None else str(version),
            columns={str(k): str(v) for k, v in _dict(raw.get("columns")).items()},
            packages=_dict(raw.get("packages")),
            splits={str(k): SplitEntry.from_dict(str(k), v) for k, v in _dict(raw.get("splits")).items()},
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": self.format,
            "schema_version": self.schema_version,
            "columns": self.columns,
            "packages": self.packages,
            "splits": {name: s.to_dict() for name, s in self.splits.items()},
            "rows": self.split_rows,
        }

    def check_readable(self, file: str | Path) -> None:
        """A :class:`DataError` when the folder is of a format generation this syfis does not read."""
        if self.format is not None and self.format not in READABLE_INFO_FORMATS:
            raise DataError(
                file, "format", f"info.json format {self.format!r} is not one this syfis reads "
                f"({', '.join(READABLE_INFO_FORMATS)})",
                "rebuild with this syfis, or use the syfis that built it",
            )
        if self.schema_version is not None and self.schema_version not in READABLE_SCHEMA_VERSIONS:
            raise DataError(
                file, "schema_version", f"schema version {self.schema_version!r} is not one this syfis "
                f"reads ({', '.join(READABLE_SCHEMA_VERSIONS)})",
                "rebuild with this syfis, or use the syfis that built it",
            )

    @property
    def split_rows(self) -> dict[str, int]:
        return {name: s.rows for name, s in self.splits.items() if s.rows is not None}

    @property
    def shards(self) -> list[ShardRecord]:
        return [shard for s in self.splits.values() for shard in s.shards]

    @property
    def drop_reasons(self) -> dict[str, dict[str, int]]:
        """Per split: steps dropped by reason, and trajectories dropped (prefixed ``trajectory:``)."""
        out = {}
        for name, s in self.splits.items():
            reasons = dict(s.dropped_steps)
            reasons.update({f"trajectory: {k}": v for k, v in s.dropped_trajectories.items()})
            if reasons:
                out[name] = reasons
        return out


def info_path(root: str | Path) -> Path:
    return Path(root) / INFO_PATH


def load_info(root: str | Path, missing_ok: bool = False, check: bool = True) -> DatasetInfo | None:
    """``root/meta/info.json`` parsed; a :class:`DataError` when missing (unless ``missing_ok``: None),
    malformed, or (``check``) of a format this syfis does not read."""
    path = info_path(root)
    if not path.is_file():
        if missing_ok:
            return None
        raise DataError(
            path, "", "meta/info.json is missing",
            "the build did not finish; rerun `syfis build` with the same --out",
        )
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DataError(path, "", f"malformed JSON: {e}", "rerun `syfis build` to rewrite it") from None
    info = DatasetInfo.from_dict(raw, path)
    if check:
        info.check_readable(path)
    return info


def write_json_atomic(path: Path, data: object) -> None:
    """Write to a temporary name unique to this process, then rename: readers never see half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n", encoding="utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_info(root: str | Path, info: DatasetInfo) -> None:
    write_json_atomic(info_path(root), info.to_dict())
