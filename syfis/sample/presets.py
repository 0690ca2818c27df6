"""Sample-world presets: the small default world, and the ablation world where landmarks decide moves.

``default`` is the world of the tests and the pinned build digests (13 houses, 584 paths); its view
features carry the camera's room in all 36 views and its instructions name landmarks only in passing.
``ablation`` is the world of the translator ablation (issue 18, ``docs/sample_world.md``): more houses,
objects annotated out to 5 m, view features that describe each view's own 30° sector — its objects and
the rooms it looks into (:mod:`syfis.sample.cues`, :mod:`syfis.sample.view_rooms`) — and instructions
that name, at motion-ambiguous moves, an object or room seen toward the target only.
"""

from __future__ import annotations

from dataclasses import dataclass

from syfis.errors import SyfisError


@dataclass(frozen=True)
class WorldPreset:
    num_train_houses: int
    num_unseen_houses: int
    num_test_houses: int
    paths_per_house: int
    val_seen_paths_per_house: int
    view_rooms: bool  # features: room evidence per view (what it looks into), not the camera's room
    landmark_moves: bool  # instructions: a cue at each motion-ambiguous move that has one
    room_weight: float  # of the room vector(s) in a view's feature
    annotation_range: float  # metres: objects seen within it are annotated (and in the features)
    noise_std: float  # of the features' Gaussian noise
    one_edge_per_view: bool  # thin the edges so that no two candidates share a view (where it can)


PRESETS: dict[str, WorldPreset] = {
    "default": WorldPreset(8, 3, 2, 40, 8, view_rooms=False, landmark_moves=False, room_weight=0.3,
                           annotation_range=2.5, noise_std=0.05, one_edge_per_view=False),
    # 12 held-out houses × 40 paths × 3 = 1,440 val_unseen instructions; 30 train houses × 40 paths
    # × 3 = 3,600 train instructions (the default world has 960).
    "ablation": WorldPreset(30, 12, 2, 40, 8, view_rooms=True, landmark_moves=True, room_weight=0.5,
                            annotation_range=5.0, noise_std=0.03, one_edge_per_view=True),
}


def world_preset(name: str) -> WorldPreset:
    if name not in PRESETS:
        raise SyfisError(f"unknown sample-world preset {name!r}: choose one of {', '.join(PRESETS)}")
    return PRESETS[name]
