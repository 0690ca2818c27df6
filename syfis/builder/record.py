"""What a finished build records, and its two one-line failure messages.

- :func:`write_split`: the split's entry in ``meta/info.json`` (with the format, the columns and the
  package versions) and the dataset card, under the folder's lock;
- :func:`portable_inputs` / :func:`portable_config`: every path as info.json records it, so a moved
  output folder still describes itself;
- :func:`empty_build_message` and :func:`disk_full_message`: what to tell the user when a build wrote
  no row, or the disk filled up (with roughly how much more space it needs).
"""

from __future__ import annotations

import platform
from pathlib import Path

from syfis.builder.config import PATH_FLAGS
from syfis.builder.output import OutputDir, write_card
from syfis.builder.shards import DiskFull, shard_bounds
from syfis.dataset import INFO_FORMAT, SCHEMA, SCHEMA_VERSION, ShardCounts, SplitEntry, portable_path


def package_versions() -> dict:
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for dist in ("syfis", "numpy", "pyarrow"):
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            out[dist] = None
    return out


def write_split(out: OutputDir, entry: SplitEntry) -> None:
    """Put ``entry`` into ``meta/info.json`` (other splits kept) and rewrite the dataset card."""
    with out.locked():
        info = out.read_info()
        info.format, info.schema_version = INFO_FORMAT, SCHEMA_VERSION
        info.columns = {f.name: str(f.type) for f in SCHEMA}
        info.packages = package_versions()
        info.splits[entry.name] = entry
        out.write_info(info)
        write_card(out, info)


def portable_inputs(inputs: dict, root: Path) -> dict:
    """``inputs`` with every path as info.json records it (:func:`syfis.dataset.portable_path`)."""
    out = {}
    for key, value in inputs.items():
        if isinstance(value, dict) and isinstance(value.get("file"), str):
            value = {**value, "file": portable_path(value["file"], root)}
        elif key == "data_dir" and isinstance(value, str):
            value = portable_path(value, root)
        out[key] = value
    return out


def portable_config(config: dict, root: Path) -> dict:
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


def empty_build_message(entry: SplitEntry, counts: ShardCounts, root: Path) -> str:
    """One line for a build that wrote no row: the largest drop reasons, and what to check."""
    dropped = sorted(
        {**entry.dropped_steps, **{f"trajectory {k}": v for k, v in entry.dropped_trajectories.items()}}
        .items(), key=lambda kv: -kv[1],
    )
    why = ", ".join(f"{k}: {v:,}" for k, v in dropped[:4]) or "no steps"
    return (
        f"the build of {entry.name} into {root} wrote 0 rows from {counts.steps:,} steps "
        f"(dropped {why}); check the inputs and options (see meta/info.json), or pass --allow-empty "
        "if an empty split is what you want"
    )


def disk_full_message(out: OutputDir, split: str, n: int, fingerprint: str, total: int, error: DiskFull,
                      todo: list[int]) -> str:
    """One line: the folder, and roughly how much more space the unfinished shards need."""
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
