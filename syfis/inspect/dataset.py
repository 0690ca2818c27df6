"""A built SyFiS folder as `syfis inspect` sees it: shards on disk, ``meta/info.json``, column reads.

```
OUT/data/{split}-{i:05d}-of-{n:05d}.parquet   zstd Parquet shards, one row per (trajectory, step)
OUT/meta/info.json                             schema version, config, row counts, per-shard sha256/rows
OUT/README.md                                  dataset card
```

Reading is column-selective: a summary over 100k rows touches only the columns it counts.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from syfis.errors import DataError

# Per-split counts of `syfis build` that the rows can confirm (besides rows, categories, fallback).
ROW_COUNT_KEYS = ("fallback_rows", "anchor_missing", "hard_negatives", "easy_negatives")
SHARD_NAME = re.compile(r"^(?P<split>.+)-(?P<index>\d{5})-of-(?P<count>\d{5})\.parquet$")


@dataclass(frozen=True)
class ShardFile:
    """A shard named ``{split}-{index:05d}-of-{count:05d}.parquet``."""

    path: Path
    split: str
    index: int
    count: int

    @property
    def name(self) -> str:
        return self.path.name


@dataclass(frozen=True)
class ShardRecord:
    """What ``meta/info.json`` says about one shard."""

    file: str
    split: str
    rows: int | None
    sha256: str | None


@dataclass
class SplitInfo:
    """``info["splits"][split]`` as `syfis build` writes it (its own counts, config and shards)."""

    name: str
    rows: int | None = None
    complete: bool | None = None
    num_shards: int | None = None
    shards: list[ShardRecord] = field(default_factory=list)
    config: dict[str, Any] = field(default_factory=dict)
    detector_id: Any = None
    categories: dict[str, int] = field(default_factory=dict)
    fallback_rows: int | None = None
    row_counts: dict[str, int] = field(default_factory=dict)  # anchor_missing, hard_negatives, easy_negatives
    rows_by_num_negatives: dict[str, int] = field(default_factory=dict)
    dropped_steps: dict[str, int] = field(default_factory=dict)
    dropped_trajectories: dict[str, int] = field(default_factory=dict)


def _int_or_none(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def _counts(value: Any) -> dict[str, int]:
    if not isinstance(value, dict):
        return {}
    return {str(k): v for k, v in value.items() if _int_or_none(v) is not None}


@dataclass
class DatasetInfo:
    """The parts of ``meta/info.json`` inspect relies on (keys of ``syfis.builder.pipeline.run_build``).

    ``{format, schema_version, columns: {name: arrow type}, packages, rows: {split: n},
    splits: {split: {rows, complete, num_shards, shards: [{file, rows, bytes, sha256}], config,
    detector_id, categories, fallback_rows, rows_by_num_negatives, dropped_steps, dropped_trajectories, …}}}``
    """

    raw: dict[str, Any]
    schema_version: Any = None
    columns: dict[str, str] = field(default_factory=dict)
    splits: dict[str, SplitInfo] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, raw: dict[str, Any], file: Path) -> DatasetInfo:
        if not isinstance(raw, dict):
            raise DataError(file, "", "meta/info.json is not a JSON object", "rebuild with `syfis build`")
        columns = raw.get("columns") if isinstance(raw.get("columns"), dict) else {}
        info = cls(
            raw=raw,
            schema_version=raw.get("schema_version"),
            columns={str(k): str(v) for k, v in columns.items()},
        )
        splits = raw.get("splits") if isinstance(raw.get("splits"), dict) else {}
        for name, entry in splits.items():
            entry = entry if isinstance(entry, dict) else {}
            split = SplitInfo(
                name=name,
                rows=_int_or_none(entry.get("rows")),
                complete=entry.get("complete") if isinstance(entry.get("complete"), bool) else None,
                num_shards=_int_or_none(entry.get("num_shards")),
                config=entry.get("config") if isinstance(entry.get("config"), dict) else {},
                detector_id=entry.get("detector_id"),
                categories=_counts(entry.get("categories")),
                fallback_rows=_int_or_none(entry.get("fallback_rows")),
                row_counts={k: entry[k] for k in ROW_COUNT_KEYS if _int_or_none(entry.get(k)) is not None},
                rows_by_num_negatives=_counts(entry.get("rows_by_num_negatives")),
                dropped_steps=_counts(entry.get("dropped_steps")),
                dropped_trajectories=_counts(entry.get("dropped_trajectories")),
            )
            for shard in entry.get("shards") or []:
                shard = shard if isinstance(shard, dict) else {"file": str(shard)}
                sha = shard.get("sha256")
                split.shards.append(
                    ShardRecord(
                        Path(str(shard.get("file", ""))).name,
                        name,
                        _int_or_none(shard.get("rows")),
                        sha if isinstance(sha, str) else None,
                    )
                )
            info.splits[name] = split
        return info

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


class BuiltDataset:
    """An output folder of `syfis build`."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DataError(
                self.root, "", "dataset folder not found", "pass the --out folder of `syfis build`"
            )
        if not self.data_dir.is_dir():
            raise DataError(
                self.root,
                "",
                "not a built SyFiS dataset: it has no data/ folder",
                "pass the --out folder of `syfis build`",
            )

    @property
    def data_dir(self) -> Path:
        return self.root / "data"

    @property
    def info_path(self) -> Path:
        return self.root / "meta" / "info.json"

    def read_info(self) -> DatasetInfo:
        """The parsed ``meta/info.json``; a :class:`DataError` when missing or malformed."""
        path = self.info_path
        if not path.is_file():
            raise DataError(
                path,
                "",
                "meta/info.json is missing",
                "the build did not finish; rerun `syfis build` with the same --out",
            )
        try:
            raw = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise DataError(path, "", f"malformed JSON: {e}", "rerun `syfis build` to rewrite it") from None
        return DatasetInfo.from_dict(raw, path)

    def info_or_none(self) -> DatasetInfo | None:
        try:
            return self.read_info()
        except DataError:
            return None

    def shard_files(self) -> list[ShardFile]:
        """Complete-named shards on disk, sorted by (split, index)."""
        shards = []
        for path in self.data_dir.iterdir():
            m = SHARD_NAME.match(path.name)
            if m and path.is_file():
                shards.append(ShardFile(path, m.group("split"), int(m.group("index")), int(m.group("count"))))
        return sorted(shards, key=lambda s: (s.split, s.index))

    def stray_files(self) -> list[Path]:
        """Files in data/ that are not complete shards (temporary names left by an interrupted build)."""
        return sorted(p for p in self.data_dir.iterdir() if not SHARD_NAME.match(p.name))

    def splits(self) -> list[str]:
        seen: list[str] = []
        for shard in self.shard_files():
            if shard.split not in seen:
                seen.append(shard.split)
        return seen

    def files_of(self, split: str | None) -> list[ShardFile]:
        shards = self.shard_files()
        if split is None:
            return shards
        chosen = [s for s in shards if s.split == split]
        if not chosen:
            have = ", ".join(self.splits()) or "none"
            raise DataError(
                self.data_dir,
                "",
                f"no shards for split {split!r} (splits here: {have})",
                "pick one of the listed splits with --split",
            )
        return chosen

    def read(self, columns: list[str] | None = None, split: str | None = None):
        """One pyarrow Table of the requested columns over the split's shards (all splits when None)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        shards = self.files_of(split)
        if not shards:
            raise DataError(
                self.data_dir,
                "",
                "no Parquet shards in data/",
                "the build wrote nothing; rerun `syfis build`",
            )
        tables = []
        for shard in shards:
            try:
                # ParquetFile, not read_table: the latter pulls in pyarrow.dataset and pandas (~2 s).
                parquet = pq.ParquetFile(shard.path)
                names = parquet.schema_arrow.names
                wanted = None if columns is None else [c for c in columns if c in names]
                tables.append(parquet.read(columns=wanted))
            except (OSError, pa.ArrowException) as e:
                raise DataError(
                    shard.path,
                    "",
                    f"unreadable Parquet shard: {e}",
                    "run `syfis inspect OUT --validate`, then rebuild the damaged shard",
                ) from None
        return pa.concat_tables(tables, promote_options="permissive")
