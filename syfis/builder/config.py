"""The configuration of a build: one frozen, typed value, from defaults < config file < command line.

A config file (YAML or JSON) holds the command line's flag names, with ``-`` or ``_`` (``theta-h``,
``clip_model``), and optionally a ``detector_options`` mapping of the same detector flags — the shape
a build saves in ``meta/info.json``, so a saved config can be passed back with ``--config``. Every key
is checked: an unknown one is an error naming it and the allowed ones.

The defaults live here (the dataclass fields) and in the detectors and the motion rule for their own
parameters (None = "that component's default"); the build's first stage resolves every None that
depends on the inputs (detector, data dir, thresholds, shard count) and saves that resolved config.
"""

from __future__ import annotations

import os
import re
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import ClassVar

from syfis.builder.selection import check_rule
from syfis.builder.sets import NO_DISTINCTIVE_POLICIES
from syfis.dataset import DEFAULT_TEMPLATE
from syfis.errors import DataError, SyfisError
from syfis.io import configfile
from syfis.io.configfile import DataclassConfig

DEFAULT_OUT = "syfis-out"
# Flags that name files or folders (of the build and of the detectors): ``~`` is expanded when they are
# read, and meta/info.json records them portably (syfis.dataset.portable_path).
PATH_FLAGS = ("data_dir", "trajectories", "landmark_table", "phrases", "out",
              "annotations", "mapping", "views", "image_embeddings", "vocab")
DEFAULT_TRAJECTORIES_PER_SHARD = 50_000
_SPLIT_NAME = re.compile(r"^[A-Za-z0-9_]+$")


def _key(name: object) -> str:
    return str(name).replace("-", "_")


def _check_types(cls: type, values: dict, source: str) -> None:
    """Each value has its field's declared type (YAML makes ``"3"`` and ``3`` easy to confuse)."""
    kinds = {"int": int, "float": (int, float), "str": str, "bool": bool}
    declared_of = {f.name: str(f.type).replace(" ", "").split("|") for f in fields(cls)}
    for name, value in values.items():
        declared = declared_of[name]
        wanted = [kinds[t] for t in declared if t in kinds]
        if (value is None and "None" in declared) or not wanted:
            continue
        is_bool = isinstance(value, bool)
        if not any(isinstance(value, k) for k in wanted) or (is_bool and "bool" not in declared):
            type_text = " or ".join(declared)
            raise DataError(source, f"key {name!r}", f"expected {type_text}, got {value!r}")


@dataclass(frozen=True)
class DetectorOptions(DataclassConfig):
    """Options of one detector; field names are the ``syfis build`` flag names."""

    NAME: ClassVar[str] = ""

    def detector_flags(self) -> dict:
        """The options that are set (None = the detector's own default)."""
        return {k: v for k, v in asdict(self).items() if v is not None}

    def detector_kwargs(self) -> dict:
        """Keyword arguments of ``make_detector``."""
        return self.detector_flags()


@dataclass(frozen=True)
class AnnotationsOptions(DetectorOptions):
    """The ``annotations`` detector (REVERIE BBox files); default folder: DATA_DIR/reverie_bbox."""

    KIND: ClassVar[str] = "annotations detector"
    NAME: ClassVar[str] = "annotations"
    annotations: str | None = None
    mapping: str | None = None


@dataclass(frozen=True)
class ClipOptions(DetectorOptions):
    """The ``clip`` detector; default views: the data dir's first view-image folder."""

    KIND: ClassVar[str] = "clip detector"
    NAME: ClassVar[str] = "clip"
    views: str | None = None
    image_embeddings: str | None = None
    feature_stage: str | None = None  # which layer --image-embeddings vectors come from (auto-detected)
    clip_model: str | None = None
    clip_pretrained: str | None = None
    vocab: str | None = None
    prompt: str | None = None
    tau: float | None = None
    device: str | None = None

    def detector_kwargs(self) -> dict:
        renamed = {"clip_model": "model", "clip_pretrained": "pretrained"}
        return {renamed.get(k, k): v for k, v in self.detector_flags().items()}


# p(phrase) ∝ count^0.5: "stop at" (1,160 R2R uses) 11x as likely as "stop past" (9), not 129x.
DEFAULT_PHRASE_TEMPERATURE = 0.5

DETECTOR_OPTIONS: dict[str, type[DetectorOptions]] = {"annotations": AnnotationsOptions, "clip": ClipOptions}
_DETECTOR_FLAGS = {f.name: cls for cls in DETECTOR_OPTIONS.values() for f in fields(cls)}


@dataclass(frozen=True)
class BuildConfig(DataclassConfig):
    """Everything that decides a build's rows, plus how it runs (``workers``, shard selection, out).

    Field names are the flag names. ``detector_options`` is typed by the detector: given flags of one
    detector and no ``--detector``, the build checks that the detector it picks is that one.
    """

    KIND: ClassVar[str] = "build"

    split: str = "train"
    data_dir: str | None = None
    trajectories: str | None = None
    detector: str | None = None
    detector_options: DetectorOptions | None = None
    top_k: int | None = None
    landmark_table: str | None = None
    out: str = DEFAULT_OUT
    workers: int = 1
    num_shards: int | None = None
    shard_index: int | None = None
    trajectories_per_shard: int = DEFAULT_TRAJECTORIES_PER_SHARD
    seed: int = 0
    motion_rule: str = "paper"
    landmark_rule: str = "default"
    # The default rule draws motion phrases with p ∝ (R2R count)^T (docs/build.md, phrase draws);
    # the paper rule draws them uniformly and ignores it.
    phrase_temperature: float = DEFAULT_PHRASE_TEMPERATURE
    theta_h: float | None = None
    theta_e: float | None = None
    phrases: str | None = None
    no_distinctive: str = "top1"
    negatives: int = 3
    hard_negatives: int = 1
    template: str = DEFAULT_TEMPLATE
    overwrite: bool = False

    def __post_init__(self) -> None:
        if self.detector is not None and self.detector not in DETECTOR_OPTIONS:
            raise SyfisError(
                f"unknown detector {self.detector!r} (known: {', '.join(sorted(DETECTOR_OPTIONS))})"
            )
        options = self.detector_options
        if self.detector is not None and options is not None and self.detector != options.NAME:
            given = ", ".join(f"--{k.replace('_', '-')}" for k in options.detector_flags())
            raise SyfisError(
                f"{given or 'those options'}: options of the {options.NAME} detector, but the build "
                f"uses the {self.detector} detector (pass --detector {options.NAME}, or drop them)"
            )
        if not _SPLIT_NAME.match(self.split):
            raise SyfisError(
                f"split name {self.split!r} may hold only letters, digits and '_' "
                "(it names the shard files and the dataset split)"
            )
        check_rule(self.landmark_rule)
        if not 0 <= self.phrase_temperature <= 1:
            raise SyfisError(
                f"--phrase-temperature must be between 0 (uniform) and 1 (R2R's frequencies), "
                f"got {self.phrase_temperature}"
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
        if self.top_k is not None and self.top_k < 1:
            raise SyfisError(f"--top-k must be at least 1, got {self.top_k}")

    def to_dict(self) -> dict:
        """The flag-named mapping a config file holds (``detector_options`` nested), see ``from_flags``."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["detector_options"] = None if self.detector_options is None else self.detector_options.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: dict, source: str = "config") -> BuildConfig:
        return cls.from_flags(data, source)

    @classmethod
    def from_flags(cls, values: dict, source: str = "config", base: BuildConfig | None = None) -> BuildConfig:
        """``base`` (default: the defaults) refined by flag-named ``values``; None values are unset."""
        build, detector = _split_flags(values, source)
        _check_types(cls, build, source)
        start = base or cls()
        if start.detector_options is not None:
            detector = {**start.detector_options.detector_flags(), **detector}
        options = _detector_options(build.get("detector", start.detector), detector, source)
        return start.override(**build, detector_options=options)

    def override(self, **changes) -> BuildConfig:
        changes = {k: v for k, v in changes.items() if v is not None}
        try:
            return replace(self, **changes)
        except (TypeError, ValueError) as e:
            raise DataError("config", "", f"invalid build config: {e}") from None

    def rows_config(self) -> dict:
        """The settings that decide the rows, without any path (the fingerprint's part of the config).

        Inputs (trajectories, graphs, phrase files, landmark lookups, detector id) enter the
        fingerprint as checksums, so a moved data dir or output folder keeps complete shards. The
        detector is there as the table's detector id: a build that detected the landmarks and one given
        that table (``--landmark-table``, no ``--detector``) write the same shards.
        """
        skip = {"workers", "shard_index", "out", "overwrite", "data_dir", "trajectories", "landmark_table",
                "phrases", "detector", "detector_options", "top_k", "trajectories_per_shard"}
        return {k: v for k, v in self.to_dict().items() if k not in skip}


def _split_flags(values: dict, source: str) -> tuple[dict, dict]:
    """Flag-named ``values`` → (build fields, detector options); unknown keys are errors."""
    build_fields = {f.name for f in fields(BuildConfig)} - {"detector_options"}
    build: dict = {}
    detector: dict = {}
    for key, value in values.items():
        name = _key(key)
        if name == "detector_options":
            if value is None:
                continue
            if not isinstance(value, dict):
                raise DataError(source, f"key {key!r}", "detector_options must map detector flags to values")
            for sub, sub_value in value.items():
                sub_name = _key(sub)
                if sub_name == "top_k":
                    build["top_k"] = sub_value
                elif sub_name in _DETECTOR_FLAGS:
                    detector[sub_name] = sub_value
                else:
                    raise DataError(
                        source, f"detector_options key {sub!r}", "unknown detector option",
                        f"allowed: {', '.join(sorted({*_DETECTOR_FLAGS, 'top_k'}))}",
                    )
        elif name in build_fields:
            build[name] = value
        elif name in _DETECTOR_FLAGS:
            detector[name] = value
        else:
            allowed = sorted(build_fields | set(_DETECTOR_FLAGS) | {"detector_options"})
            raise DataError(source, f"key {key!r}", "unknown build option",
                            f"known options: {', '.join(allowed)}")
    return _as_text(build), _as_text(detector)


def _as_text(values: dict) -> dict:
    """Set values, paths as strings; ``~`` expanded in path flags (info.json records paths as ``~/…``)."""
    out = {}
    for k, v in values.items():
        if v is None:
            continue
        v = str(v) if isinstance(v, Path) else v
        out[k] = os.path.expanduser(v) if k in PATH_FLAGS and isinstance(v, str) else v
    return out


def _detector_options(name: str | None, values: dict, source: str) -> DetectorOptions | None:
    """The typed options of detector ``name`` (or of the one detector ``values`` belong to)."""
    if not values:
        return None
    owners = {_DETECTOR_FLAGS[k] for k in values}
    if name is None:
        if len(owners) > 1:
            raise DataError(source, "", f"options of two detectors given: {', '.join(sorted(values))}",
                            "pass --detector and only its options")
        cls = owners.pop()
    else:
        cls = DETECTOR_OPTIONS.get(name)
        if cls is None:
            raise SyfisError(f"unknown detector {name!r} (known: {', '.join(sorted(DETECTOR_OPTIONS))})")
        stray = sorted(k for k in values if _DETECTOR_FLAGS[k] is not cls)
        if stray:
            raise DataError(source, f"key {stray[0]!r}", f"not an option of the {name} detector",
                            f"its options: {', '.join(f.name for f in fields(cls))}, top_k")
    _check_types(cls, values, source)
    return cls.from_dict(values, source=source)


def read_config_file(path: str | Path) -> dict:
    """The flag-named mapping of a YAML or JSON build config file (checked by ``BuildConfig.from_flags``)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "", "config file not found")
    return configfile.read_config_file(path)


def resolve_config(file_options: dict, cli_options: dict, source: str = "config") -> BuildConfig:
    """Defaults, refined by the config file's options, refined by the command line's (None = unset)."""
    config = BuildConfig.from_flags(file_options, source=source)
    return BuildConfig.from_flags(cli_options, source="command line", base=config)
