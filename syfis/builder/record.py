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
from syfis.dataset import (
    INFO_FORMAT,
    SCHEMA_VERSION,
    SCHEMA_WITH_TIER,
    ShardCounts,
    SplitEntry,
    portable_path,
)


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
        info.columns = {f.name: str(f.type) for f in SCHEMA_WITH_TIER}  # tier: default-rule splits only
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
                      todo: list[int], spill_bytes: int = 0) -> str:
    """One line: the folder, and roughly how much more space the rerun needs: the unfinished shards and
    the temporary spill (``spill_bytes``, in meta/.spill-*), which the rerun writes again."""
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
    shards = per_traj * left
    spill = f", {_size(spill_bytes)} for its temporary spill in meta/" if spill_bytes else ""
    amount = (f"about {_size(shards + spill_bytes)} ({_size(shards)} for the shards of the {left:,} "
              f"trajectories still to write{spill})" if per_traj else
              f"more space (the shards' size is unknown{spill})")
    # the spill is removed right after this message: its bytes are free for the rerun
    free = out.free_bytes() + spill_bytes
    return (
        f"no space left on the device of {out.root}: the build needs {amount}, {_size(free)} are free "
        f"once its temporaries are removed — free space and rerun the same command; {out.kept_now(split)}"
    )


def full_before_shards_message(out: OutputDir, split: str, error: OSError, spill_bytes: int) -> str:
    """One line for a disk that filled before the shard stage (the spill, the landmark table): what the
    spill had reached (a lower bound of what the build needs) and what is kept now."""
    where = f" writing {error.filename}" if error.filename else ""
    need = (f"its temporary spill (meta/.spill-*, removed) alone needs more than {_size(spill_bytes)}, and "
            "the shards come after it" if spill_bytes else "the size it needs is unknown")
    return (f"no space left on the device of {out.root}{where}: {need} ({_size(out.free_bytes())} free now) "
            f"— free space and rerun the same command; {out.kept_now(split)}")


def _size(n: float) -> str:
    if n >= 2**30:
        return f"{n / 2**30:,.1f} GiB"
    return f"{n / 2**20:,.1f} MiB" if n >= 2**20 else f"{n / 2**10:,.0f} KiB"
