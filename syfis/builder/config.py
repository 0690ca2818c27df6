"""The resolved configuration of a build: defaults < config file (YAML/JSON) < command-line options."""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

from syfis import configfile
from syfis.builder.columns import DEFAULT_TEMPLATE
from syfis.builder.sets import NO_DISTINCTIVE_POLICIES
from syfis.errors import DataError, SyfisError

DEFAULT_OUT = "syfis-out"
DEFAULT_TRAJECTORIES_PER_SHARD = 50_000
_SPLIT_NAME = re.compile(r"^[A-Za-z0-9_]+$")


@dataclass
class BuildConfig:
    """Everything that decides a build's rows, plus how it runs (``workers``, shard selection, out)."""

    split: str = "train"
    data_dir: str | None = None
    trajectories: str | None = None
    detector: str | None = None
    detector_options: dict = field(default_factory=dict)
    landmark_table: str | None = None
    out: str = DEFAULT_OUT
    workers: int = 1
    num_shards: int | None = None
    shard_index: int | None = None
    trajectories_per_shard: int = DEFAULT_TRAJECTORIES_PER_SHARD
    seed: int = 0
    motion_rule: str = "paper"
    theta_h_deg: float | None = None
    theta_e_deg: float | None = None
    phrases: str | None = None
    no_distinctive: str = "top1"
    negatives: int = 3
    hard_negatives: int = 1
    template: str = DEFAULT_TEMPLATE
    overwrite: bool = False

    def validate(self) -> BuildConfig:
        if not _SPLIT_NAME.match(self.split):
            raise SyfisError(
                f"split name {self.split!r} may hold only letters, digits and '_' "
                "(it names the shard files and the dataset split)"
            )
        if self.no_distinctive not in NO_DISTINCTIVE_POLICIES:
            raise SyfisError(
                f"--no-distinctive must be one of {', '.join(NO_DISTINCTIVE_POLICIES)}, "
                f"got {self.no_distinctive!r}"
            )
        if not 0 <= self.negatives <= 98:
            raise SyfisError(f"--negatives must be between 0 and 98, got {self.negatives}")
        if not 0 <= self.hard_negatives <= self.negatives:
            raise SyfisError(
                f"--hard-negatives must be between 0 and --negatives ({self.negatives}), "
                f"got {self.hard_negatives}"
            )
        if self.workers < 1:
            raise SyfisError(f"--workers must be at least 1, got {self.workers}")
        if self.num_shards is not None and self.num_shards < 1:
            raise SyfisError(f"--num-shards must be at least 1, got {self.num_shards}")
        if self.shard_index is not None:
            if self.num_shards is None:
                raise SyfisError("--shard-index needs --num-shards (the same N on every machine)")
            if not 0 <= self.shard_index < self.num_shards:
                raise SyfisError(f"--shard-index must be in 0..{self.num_shards - 1}, got {self.shard_index}")
        if self.trajectories_per_shard < 1:
            raise SyfisError("trajectories_per_shard must be at least 1")
        return self

    def rows_config(self) -> dict:
        """The settings that decide the rows (a fingerprint of these guards resumed shards)."""
        skip = {"workers", "shard_index", "out", "overwrite", "data_dir", "trajectories", "landmark_table"}
        return {k: v for k, v in asdict(self).items() if k not in skip}


def read_config_file(path: str | Path) -> dict:
    """Build options from a YAML or JSON file; keys are option names with ``-`` or ``_``."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "", "config file not found")
    data = configfile.read_config_file(path)
    known = {f.name for f in fields(BuildConfig)}
    out = {}
    for key, value in data.items():
        name = str(key).replace("-", "_")
        if name not in known:
            raise DataError(
                path, f"key {key!r}", "unknown build option", f"known options: {', '.join(sorted(known))}"
            )
        out[name] = value
    return out


def resolve_config(file_options: dict, cli_options: dict) -> BuildConfig:
    """Defaults, overridden by the config file, overridden by options given on the command line."""
    merged = {**file_options, **{k: v for k, v in cli_options.items() if v is not None}}
    detector_options = {**file_options.get("detector_options", {}), **cli_options.get("detector_options", {})}
    merged["detector_options"] = detector_options
    try:
        return BuildConfig(**merged).validate()
    except TypeError as e:
        raise SyfisError(f"bad build option: {e}") from None
