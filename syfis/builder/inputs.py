"""Stage 0 of a build: where it reads from, and which detector fills its landmark table.

:func:`open_inputs` finds the data dir (or the built-in sample world) and the trajectory file;
:func:`resolve_detector` fills in the detector, its default folders and the table path that depend
on them, so that every later stage sees a config with no input-dependent default left open.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from syfis.builder.config import DETECTOR_OPTIONS, BuildConfig
from syfis.builder.output import LANDMARKS_DIR, OutputDir
from syfis.errors import DataError, SyfisError
from syfis.io.owners import file_target


@dataclass(frozen=True)
class Inputs:
    """Where the build reads from: the data dir (or the sample world) and the trajectory file."""

    data: object  # syfis.data.datadir.DataDir
    trajectories: Path
    sample_world: bool


def open_inputs(config: BuildConfig, say) -> Inputs:
    """The data dir (or the sample world), the trajectory file, and whether it is the sample world."""
    from syfis.data.datadir import DataDir

    sample = False
    if config.data_dir is not None:
        data = DataDir.open(config.data_dir)
    else:
        from syfis.sample import default_sample_world

        data = default_sample_world()
        sample = True
        say(
            f"[yellow]No --data-dir given: building the built-in sample world at {data.root} "
            "(synthetic houses, not R2R).[/]"
        )
    if config.trajectories is not None:
        traj_file = Path(config.trajectories)
    else:
        traj_file = data.r2r_file(config.split)
        if not traj_file.is_file():
            have = ", ".join(data.splits()) or "none"
            raise DataError(
                traj_file,
                "",
                f"no R2R file for split {config.split!r} (splits here: {have})",
                "pass --trajectories FILE for other R2R-format files, e.g. an augmentation set",
            )
    return Inputs(data, traj_file, sample)


def resolve_detector(config: BuildConfig, inputs: Inputs, out: OutputDir) -> BuildConfig:
    """The config with the detector, its default folders and the landmark table path filled in.

    A given ``--landmark-table`` that exists, with no ``--detector``, is used as it is (detector None).
    """
    table_path = None
    if config.landmark_table:  # a folder given where the table goes is refused, not written beside
        table_path = file_target(config.landmark_table, "--landmark-table", "landmarks.parquet")
    if (
        config.detector is None
        and table_path is not None
        and (table_path.is_file() or table_path.with_name(table_path.name + ".parts").is_dir())
    ):
        return config
    data = inputs.data
    name = config.detector
    if name is None:
        name = "annotations" if data.annotations_dir.is_dir() else "clip"
    options = config.detector_options or DETECTOR_OPTIONS[name]()
    if name != options.NAME:
        flags = ", ".join(f"--{k.replace('_', '-')}" for k in options.detector_flags())
        raise SyfisError(
            f"{flags}: options of the {options.NAME} detector, but without --detector this data dir "
            f"uses the {name} detector (pass --detector {options.NAME})"
        )
    if name == "annotations" and options.annotations is None:
        if not data.annotations_dir.is_dir():
            raise SyfisError("the annotations detector needs --annotations DIR (REVERIE BBox files)")
        options = replace(options, annotations=str(data.annotations_dir))
    if name == "clip" and options.views is None and options.image_embeddings is None:
        dirs = data.views_dirs()
        if dirs:
            options = replace(options, views=str(dirs[0]))
    table_path = table_path or out.root / LANDMARKS_DIR / f"{name}.parquet"
    return replace(config, detector=name, detector_options=options, landmark_table=str(table_path))
