"""SyFiS assembly (docs/design.md §5, §6): landmark sets per step, triplets, sharded Parquet output.

The CLI verb ``syfis build`` calls :func:`run_build`; the pure pieces (``sets``, ``assembly``,
``draws``) are usable on their own. Import cost is numpy + pyarrow; nothing heavier.
"""

from syfis.builder.config import BuildConfig, read_config_file, resolve_config
from syfis.builder.sets import LandmarkSets, Positive, choose_positive, landmark_sets, other_views

__all__ = [
    "BuildConfig",
    "LandmarkSets",
    "Positive",
    "choose_positive",
    "landmark_sets",
    "other_views",
    "read_config_file",
    "resolve_config",
    "run_build",
]


def run_build(config: BuildConfig, say=print, progress_factory=None, allow_empty: bool = False) -> dict:
    """Build one split (see :mod:`syfis.builder.pipeline`)."""
    from syfis.builder.pipeline import run_build as _run

    return _run(config, say, progress_factory, allow_empty)
