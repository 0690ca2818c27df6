"""The writer's side of the output folder (its layout and info.json live in :mod:`syfis.dataset`).

Parquet shards are written atomically, each followed by its completion record; info.json and the
card are rewritten after every build of a split.

A shard is complete when its Parquet file exists under its final name *and* its completion record
carries the current build's fingerprint. The file is written under a temporary name unique to the
process (``.{name}.{pid}.tmp``) and renamed only after the record is in place, so a killed build never
leaves a file that looks complete and two processes never write the same temporary file.

A build holds a lock on what it writes (the split, or one shard of it with ``--shard-index``) for its
whole run; a second build of the same thing stops at once, naming the process that holds the lock.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path

from syfis import dataset as ds
from syfis.dataset import DatasetInfo, ShardCounts, shard_name, write_json_atomic
from syfis.errors import SyfisError
from syfis.io.owners import claim_folder, owner_of

INFO_FORMAT = ds.INFO_FORMAT
__all__ = ["INFO_FORMAT", "OutputDir", "BuildLocked", "dataset_card", "shard_name", "write_card",
           "write_json_atomic", "is_disk_full"]


class BuildLocked(SyfisError):
    """Another process is building the same split (or shard) into the same folder."""


def is_disk_full(error: BaseException) -> bool:
    return isinstance(error, OSError) and error.errno in (errno.ENOSPC, errno.EDQUOT)


def tree_bytes(folder: Path) -> int:
    """The bytes of every file under ``folder`` (0 when it is gone)."""
    total = 0
    for f in Path(folder).rglob("*"):
        with contextlib.suppress(OSError):  # removed meanwhile
            total += f.stat().st_size if f.is_file() else 0
    return total


BUILD_VERB = "build"
LANDMARKS_DIR = "landmarks"  # the default landmark tables: OUT/landmarks/<detector>.parquet
BUILD_ENTRIES = (ds.DATA_DIR, ds.META_DIR, LANDMARKS_DIR, ds.CARD_PATH)


def _built_before_owners(folder: Path, name: str) -> bool:
    """A folder built (or being built) by a syfis that kept no ownership record: meta/ with a build's
    info.json, shard records or lock files; and a card that is the build's own (its YAML header and
    first line), not a README the user put there."""
    meta = folder / ds.META_DIR
    built = ((folder / ds.INFO_PATH).is_file() or (folder / ds.RECORDS_DIR).is_dir()
             or any(meta.glob(".build-*.lock")))
    if name not in BUILD_ENTRIES or not built:
        return False
    if name != ds.CARD_PATH:
        return True
    try:
        head = (folder / name).read_text(encoding="utf-8")[:2000]
    except (OSError, UnicodeDecodeError):
        return False
    return head.startswith("---\nconfigs:\n") and "Built by `syfis build`" in head


LEGACY = {BUILD_VERB: _built_before_owners}


class OutputDir:
    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.data = self.root / ds.DATA_DIR
        self.meta = self.root / ds.META_DIR
        self.records = self.root / ds.RECORDS_DIR

    def claim(self, overwrite: bool):
        """The folder as the build's (:func:`syfis.io.owners.claim_folder`): one holding files no build
        wrote is refused unless ``overwrite``, and those files are never replaced."""
        return claim_folder(self.root, BUILD_VERB, BUILD_ENTRIES, overwrite=overwrite, legacy=LEGACY)

    def owns(self, name: str) -> bool:
        """Whether ``name`` (a top-level entry) is the build's to replace: its own, or not there yet."""
        return not (self.root / name).exists() or owner_of(self.root, name, LEGACY) == BUILD_VERB

    def prepare(self) -> None:
        for d in (self.data, self.records):
            d.mkdir(parents=True, exist_ok=True)

    def shard_path(self, split: str, i: int, n: int) -> Path:
        return self.data / shard_name(split, i, n)

    def record_path(self, split: str, i: int, n: int) -> Path:
        return self.records / ds.ShardName(split, i, n).record_file

    def temp_path(self, split: str, i: int, n: int) -> Path:
        """This process's temporary name for shard i (pids differ between concurrent builds)."""
        return self.data / f".{shard_name(split, i, n)}.{os.getpid()}.tmp"

    def temp_files(self, split: str, i: int, n: int) -> list[Path]:
        """Temporaries of shard i left by any process (an interrupted build of ours, or an older syfis)."""
        return sorted(self.data.glob(f".{shard_name(split, i, n)}*.tmp"))

    def complete_record(self, split: str, i: int, n: int, fingerprint: str) -> dict | None:
        """The completion record of a finished shard of this build, or None."""
        shard, record = self.shard_path(split, i, n), self.record_path(split, i, n)
        if not (shard.is_file() and record.is_file()):
            return None
        try:
            data = json.loads(record.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            return None
        if not isinstance(data, dict):
            return None
        if data.get("fingerprint") != fingerprint or data.get("bytes") != shard.stat().st_size:
            return None
        # A record of an older syfis has counts in another shape: the shard is rebuilt, not misread.
        if ShardCounts.from_dict(data.get("counts")) is None:
            return None
        return data

    def existing_shards(self, split: str) -> list[Path]:
        return sorted(self.data.glob(ds.shard_glob(split)))

    def foreign_shards(self, split: str, n: int, fingerprint: str) -> list[str]:
        """Shards of ``split`` in OUT that this build would not have written (other config or shard count).

        A shard whose record carries this fingerprint is this build's even when the file is damaged
        (truncated, edited): the build rewrites it rather than refusing.
        """
        out = []
        for path in self.existing_shards(split):
            parsed = ds.parse_shard_name(path.name)
            if parsed is None or parsed.split != split:
                continue
            if parsed.count != n or self._recorded_fingerprint(split, parsed.index, n) != fingerprint:
                out.append(path.name)
        return out

    def _recorded_fingerprint(self, split: str, i: int, n: int) -> str | None:
        try:
            return json.loads(self.record_path(split, i, n).read_text(encoding="utf-8")).get("fingerprint")
        except (OSError, json.JSONDecodeError, AttributeError):
            return None

    def remove_split(self, split: str) -> None:
        for path in self.existing_shards(split):
            path.unlink()
        for path in self.records.glob(f"{split}-*.json"):
            path.unlink()

    @contextlib.contextmanager
    def build_lock(self, split: str, shard_index: int | None = None) -> Iterator[None]:
        """Held for a whole build of ``split`` (or of one shard of it): a second one fails at once.

        A build of the whole split holds ``meta/.build-{split}.lock`` exclusively; a ``--shard-index``
        build holds it shared (shard builds run side by side) plus its shard's own lock exclusively.
        ``flock`` locks vanish with the process, so a killed build never leaves a stale lock; the files
        keep the holder's pid and host only so that a refusal can name it.
        """
        self.meta.mkdir(parents=True, exist_ok=True)
        split_lock = self.meta / f".build-{split}.lock"
        with contextlib.ExitStack() as stack:
            if shard_index is None:
                self._take(stack, split_lock, exclusive=True, what=f"split {split}")
            else:
                self._take(stack, split_lock, exclusive=False, what=f"split {split}")
                shard = self.meta / f".build-{split}-{shard_index:05d}.lock"
                self._take(stack, shard, exclusive=True, what=f"shard {shard_index} of split {split}")
            yield

    def _take(self, stack: contextlib.ExitStack, path: Path, exclusive: bool, what: str) -> None:
        f = stack.enter_context(path.open("a+", encoding="utf-8"))
        try:
            fcntl.flock(f, (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holders = [f.read().strip()]
            if not holders[0]:  # held shared: by --shard-index builds, each named in its shard's lock
                holders = [
                    text for p in sorted(self.meta.glob(f"{path.stem}-*.lock"))
                    if (text := p.read_text(encoding="utf-8").strip())
                ]
            holder = "; ".join(holders) or "another process"
            raise BuildLocked(
                f"{self.root} is being built by {holder} ({what}; lock {path}): wait for it to finish, "
                "or build into another --out"
            ) from None
        f.seek(0)
        f.truncate()  # held shared, no exclusive holder exists: whatever the file says is stale
        if exclusive:
            f.write(f"pid {os.getpid()} on {socket.gethostname()} since {time.strftime('%H:%M:%S')}\n")
            f.flush()

            def release() -> None:
                f.seek(0)
                f.truncate()

            stack.callback(release)

    def drop_locks_if_unused(self) -> None:
        """Remove the build-lock files when ``meta/`` holds nothing else (a build that created it and
        failed before writing anything must leave no folder). Called while this process still holds
        the locks: a build that opened a lock file before the unlink is refused as usual, one after it
        finds a new file and a folder no one is building."""
        if not self.meta.is_dir():
            return
        entries = list(self.meta.iterdir())
        if all(p.is_file() and p.name.startswith(".build-") and p.suffix == ".lock" for p in entries):
            for p in entries:
                p.unlink(missing_ok=True)

    @contextlib.contextmanager
    def locked(self) -> Iterator[None]:
        """Serialises updates of info.json and the card between builds of different splits in OUT."""
        self.meta.mkdir(parents=True, exist_ok=True)
        with (self.root / ds.LOCK_PATH).open("w") as f:
            fcntl.flock(f, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)

    def read_info(self) -> DatasetInfo:
        """OUT's info.json, or an empty one (a new folder). A folder of another format is an error."""
        info = ds.load_info(self.root, missing_ok=True)
        return DatasetInfo() if info is None else info

    def write_info(self, info: DatasetInfo) -> None:
        ds.write_info(self.root, info)

    def free_bytes(self) -> int:
        """Free bytes on OUT's device (measured at its nearest existing folder: OUT may be gone)."""
        where = self.data
        while not where.is_dir() and where != where.parent:
            where = where.parent
        try:
            st = os.statvfs(where)
        except OSError:
            return 0
        return st.f_bavail * st.f_frsize

    def kept_now(self, split: str) -> str:
        """What an interrupted build of ``split`` leaves, as its message says it: complete shards and
        landmark tables on disk now, or that nothing is (OUT removed when it was made for nothing)."""
        if not self.root.is_dir():
            return f"nothing is kept ({self.root} was removed: no shard or landmark table was complete)"
        shards = [p for p in self.data.glob(f"{split}-*-of-*.parquet")] if self.data.is_dir() else []
        tables = sorted((self.root / LANDMARKS_DIR).glob("*.parquet"))
        parts = []
        if shards:
            parts.append(f"{len(shards)} complete shard(s) of {split}")
        if tables:
            parts.append(f"the landmark table {tables[0].relative_to(self.root)}" if len(tables) == 1
                         else f"{len(tables)} landmark tables in {self.root / LANDMARKS_DIR}")
        return "kept: " + " and ".join(parts) if parts else "no shard or landmark table is kept yet"


def dataset_card(info: DatasetInfo) -> str:
    """README.md with YAML `configs` so `datasets` loads each split under its own name.

    It holds counts and the licence, never a path: the card is what gets shared with the dataset.
    """
    splits = list(info.splits)
    # Only a build of the generated sample world is free of Matterport3D-derived data.
    synthetic = bool(splits) and all(s.sample_world for s in info.splits.values())
    lines = ["---", "configs:", "- config_name: default", "  data_files:"]
    for split in splits:
        lines += [f"  - split: {split}", f"    path: {ds.DATA_DIR}/{split}-*.parquet"]
    if synthetic:
        lines += ["license: mit"]
    else:
        lines += [
            "license: other",
            "license_name: matterport3d-academic",
            "license_link: https://kaldir.vc.in.tum.de/matterport/MP_TOS.pdf",
        ]
    lines += [
        "task_categories:",
        "- text-generation",
        "tags:",
        "- vision-and-language-navigation",
        "- r2r",
        "- syfis",
        "---",
        "",
        "# SyFiS: synthetic fine-grained sub-instructions",
        "",
        "Built by `syfis build` (VLN-Trans, Zhang & Kordjamshidi, ACL 2023): one row per (trajectory, "
        "step) with a positive sub-instruction (motion phrase + distinctive landmark), an anchor (same "
        "landmark, another verb) and negatives (hard = nondistinctive, easy = irrelevant landmarks).",
        "",
        "| split | rows | trajectories | shards | complete |",
        "|---|---:|---:|---:|---|",
    ]
    for split, s in info.splits.items():
        lines.append(
            f"| {split} | {s.rows or 0:,} | {s.trajectories_with_rows or 0:,} | "
            f"{len(s.shards)}/{s.num_shards if s.num_shards is not None else '?'} | {bool(s.complete)} |"
        )
    lines += [
        "",
        "```python",
        "from datasets import load_dataset",
        "",
        'ds = load_dataset("parquet", data_dir="OUT")  # or load_dataset("OUT"); not data_dir="OUT/data"',
        f"print(ds)  # splits: {', '.join(splits)}",
        "```",
        "",
        "Column meanings, policies and `meta/info.json` are documented in syfis `docs/build.md`.",
        "Built from syfis's synthetic sample world (no Matterport3D data)."
        if synthetic
        else "The data derive from Matterport3D / R2R / REVERIE and are under the Matterport3D academic, "
        "non-commercial terms.",
        "",
    ]
    return "\n".join(lines)


def write_card(out: OutputDir, info: DatasetInfo) -> None:
    """OUT/README.md, unless a README.md the build did not write is there (the user's: kept)."""
    if not out.owns(ds.CARD_PATH):
        return
    tmp = out.root / f".{ds.CARD_PATH}.{os.getpid()}.tmp"
    try:
        tmp.write_text(dataset_card(info), encoding="utf-8")
        os.replace(tmp, out.root / ds.CARD_PATH)
    finally:
        tmp.unlink(missing_ok=True)
