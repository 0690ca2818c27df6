"""The sample world: small procedurally generated two-floor houses written in the real data formats.

Connectivity graphs, R2R / FG-R2R episodes with template instructions, REVERIE-style per-view object
annotations, and optionally view images and per-view features — everything a syfis stage reads, so the
whole pipeline runs and is tested without Matterport3D. See ``docs/sample_world.md``.
"""

from syfis.sample.world import (
    SAMPLE_WORLD_VERSION,
    SampleWorldConfig,
    build_sample_world,
    cache_root,
    cached_sample_world,
    default_sample_world,
)

__all__ = [
    "SAMPLE_WORLD_VERSION",
    "SampleWorldConfig",
    "build_sample_world",
    "cache_root",
    "cached_sample_world",
    "default_sample_world",
]
