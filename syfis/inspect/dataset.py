"""A built SyFiS folder as `syfis inspect` sees it: shards on disk, ``meta/info.json``, column reads.

The folder's layout, shard names and info.json are defined once, in :mod:`syfis.dataset`; this module
only reads through it. Reading is column-selective: a summary over 100k rows touches only the columns
it counts.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from syfis import dataset as ds
from syfis.dataset import ROW_COUNT_KEYS, DatasetInfo, ShardRecord, SplitEntry
from syfis.errors import DataError

# The split entry under its older name (inspect's modules and tests use it).
SplitInfo = SplitEntry
__all__ = ["ROW_COUNT_KEYS", "BuiltDataset", "DatasetInfo", "ShardFile", "ShardRecord", "SplitInfo"]


@dataclass(frozen=True)
class ShardFile:
    """A shard file on disk, named ``{split}-{index:05d}-of-{count:05d}.parquet``."""

    path: Path
    split: str
    index: int
    count: int

    @property
    def name(self) -> str:
        return self.path.name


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
        return self.root / ds.DATA_DIR

    @property
    def info_path(self) -> Path:
        return ds.info_path(self.root)

    def read_info(self, check: bool = False) -> DatasetInfo:
        """The parsed ``meta/info.json``; a :class:`DataError` when missing or malformed (and, with
        ``check``, when of a format this syfis does not read — validate reports that itself)."""
        info = ds.load_info(self.root, check=check)
        assert info is not None
        return info

    def info_or_none(self) -> DatasetInfo | None:
        """The parsed ``meta/info.json``, None when there is none (a build that never finished); a
        malformed one is a :class:`DataError`, never a summary that looks like a healthy dataset's."""
        if not self.info_path.is_file():
            return None
        return self.read_info()

    def shard_files(self) -> list[ShardFile]:
        """Complete-named shards on disk, sorted by (split, index)."""
        return [
            ShardFile(path, name.split, name.index, name.count) for path, name in ds.shards_on_disk(self.root)
        ]

    def stray_files(self) -> list[Path]:
        """Files in data/ that are not complete shards (temporary names left by an interrupted build)."""
        return sorted(p for p in self.data_dir.iterdir() if ds.parse_shard_name(p.name) is None)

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
