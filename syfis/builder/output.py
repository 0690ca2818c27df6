"""The output folder: Parquet shards written atomically, their completion records, info.json, the card.

```
OUT/data/{split}-{i:05d}-of-{n:05d}.parquet     rows (zstd)
OUT/meta/shards/{split}-{i:05d}-of-{n:05d}.json completion record: fingerprint, rows, sha256, counts
OUT/meta/info.json                              schema, config, inputs, counts per split (all splits)
OUT/README.md                                   dataset card; its YAML `configs` name every split
```

A shard is complete when its Parquet file exists under its final name *and* its completion record
carries the current build's fingerprint. The file is written as ``.{name}.tmp`` and renamed only
after the record is in place, so a killed build never leaves a file that looks complete.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import uuid
from collections.abc import Iterator
from pathlib import Path

from syfis.errors import SyfisError

INFO_FORMAT = "syfis.info/1"


def shard_name(split: str, i: int, n: int) -> str:
    return f"{split}-{i:05d}-of-{n:05d}.parquet"


def write_json_atomic(path: Path, data: object) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n", encoding="utf-8")
    os.replace(tmp, path)


class OutputDir:
    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.data = self.root / "data"
        self.meta = self.root / "meta"
        self.records = self.meta / "shards"

    def prepare(self) -> None:
        for d in (self.data, self.records):
            d.mkdir(parents=True, exist_ok=True)

    def shard_path(self, split: str, i: int, n: int) -> Path:
        return self.data / shard_name(split, i, n)

    def record_path(self, split: str, i: int, n: int) -> Path:
        return self.records / shard_name(split, i, n).replace(".parquet", ".json")

    def temp_path(self, split: str, i: int, n: int) -> Path:
        return self.data / f".{shard_name(split, i, n)}.tmp"

    def complete_record(self, split: str, i: int, n: int, fingerprint: str) -> dict | None:
        """The completion record of a finished shard of this build, or None."""
        shard, record = self.shard_path(split, i, n), self.record_path(split, i, n)
        if not (shard.is_file() and record.is_file()):
            return None
        try:
            data = json.loads(record.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            return None
        if data.get("fingerprint") != fingerprint or data.get("bytes") != shard.stat().st_size:
            return None
        return data

    def existing_shards(self, split: str) -> list[Path]:
        return sorted(
            self.data.glob(f"{split}-[0-9][0-9][0-9][0-9][0-9]-of-[0-9][0-9][0-9][0-9][0-9].parquet")
        )

    def foreign_shards(self, split: str, n: int, fingerprint: str) -> list[str]:
        """Shards of ``split`` in OUT that this build would not have written (other config or shard count).

        A shard whose record carries this fingerprint is this build's even when the file is damaged
        (truncated, edited): the build rewrites it rather than refusing.
        """
        out = []
        for path in self.existing_shards(split):
            stem = path.name[len(split) + 1 : -len(".parquet")]
            i, _, total = stem.partition("-of-")
            if int(total) != n or self._recorded_fingerprint(split, int(i), n) != fingerprint:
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
    def locked(self) -> Iterator[None]:
        """Serialises updates of info.json and the card between builds writing into the same OUT."""
        self.meta.mkdir(parents=True, exist_ok=True)
        with (self.meta / ".lock").open("w") as f:
            fcntl.flock(f, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)

    def read_info(self) -> dict:
        path = self.meta / "info.json"
        if not path.is_file():
            return {}
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as e:
            raise SyfisError(
                f"{path} is not valid JSON ({e.msg}); delete it and rebuild the splits"
            ) from None

    def write_info(self, info: dict) -> None:
        write_json_atomic(self.meta / "info.json", info)


def dataset_card(info: dict) -> str:
    """README.md with YAML `configs` so `datasets` loads each split under its own name."""
    splits = list(info.get("splits", {}))
    # Only a build of the generated sample world is free of Matterport3D-derived data.
    synthetic = bool(splits) and all(
        s.get("inputs", {}).get("sample_world", False) for s in info["splits"].values()
    )
    lines = ["---", "configs:", "- config_name: default", "  data_files:"]
    for split in splits:
        lines += [f"  - split: {split}", f"    path: data/{split}-*.parquet"]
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
    for split, s in info.get("splits", {}).items():
        lines.append(
            f"| {split} | {s.get('rows', 0):,} | {s.get('trajectories_with_rows', 0):,} | "
            f"{len(s.get('shards', []))}/{s.get('num_shards', '?')} | {s.get('complete', False)} |"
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


def write_card(out: OutputDir, info: dict) -> None:
    tmp = out.root / f".README.md.{uuid.uuid4().hex[:8]}.tmp"
    tmp.write_text(dataset_card(info), encoding="utf-8")
    os.replace(tmp, out.root / "README.md")
