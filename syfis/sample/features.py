"""Per-view visual features of the sample world, consistent with its annotations.

Every object class and every room type has a fixed random unit vector (seeded). The feature of view
``ix`` at a viewpoint is

    f = Σ_objects (box area / image area) · v_class  +  ROOM_WEIGHT · v_room  +  N(0, NOISE_STD²)

over the objects annotated as visible in that view, so a model can learn what a view shows, but only
from noisy, mixed evidence. Written as HDF5, one ``(36, D)`` float32 dataset per ``"{scan}_{viewpoint}"``
(the HAMT / DUET convention); the recipe, ``D`` and the class list are stored in the file's attributes.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from syfis import geometry
from syfis.determinism import stable_seed
from syfis.sample.camera import HEIGHT, WIDTH
from syfis.sample.house import House

ROOM_WEIGHT = 0.3
NOISE_STD = 0.05
RECIPE = (
    "f = sum over visible objects of (bbox area / image area) * class_vector[name] "
    "+ room_weight * room_vector[room type] + normal(0, noise_std); vectors are seeded unit vectors"
)


def unit_vector(seed: int, kind: str, name: str, dim: int) -> np.ndarray:
    rng = np.random.default_rng(stable_seed("syfis-sample-feature", seed, kind, name))
    v = rng.standard_normal(dim)
    return (v / np.linalg.norm(v)).astype(np.float32)


def view_features(
    house: House,
    annotations: dict[str, dict],
    vid: str,
    seed: int,
    dim: int,
    class_vectors: dict[str, np.ndarray],
) -> np.ndarray:
    """(36, dim) features of one viewpoint."""
    vp = house.by_id()[vid]
    feats = np.zeros((geometry.NUM_VIEWS, dim), dtype=np.float64)
    for rec in annotations[vid].values():
        vec = class_vectors.setdefault(rec["name"], unit_vector(seed, "class", rec["name"], dim))
        for ix, (_, _, w, h) in zip(rec["visible_pos"], rec["bbox2d"], strict=True):
            feats[ix] += (w * h) / (WIDTH * HEIGHT) * vec
    feats += ROOM_WEIGHT * unit_vector(seed, "room", house.region_of(vp).kind, dim)
    noise = np.random.default_rng(stable_seed("syfis-sample-noise", seed, house.scan, vid))
    feats += noise.normal(0.0, NOISE_STD, size=feats.shape)
    return feats.astype(np.float32)


def write_features(
    path: Path, houses: list[House], annotations: dict[str, dict[str, dict]], seed: int, dim: int
) -> None:
    import h5py

    if dim < 1:
        raise ValueError(f"feature_dim must be positive, got {dim}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    class_vectors: dict[str, np.ndarray] = {}
    with h5py.File(tmp, "w", track_order=False) as f:
        for house in houses:
            for vp in house.viewpoints:
                if vp.included:
                    data = view_features(house, annotations[house.scan], vp.vid, seed, dim, class_vectors)
                    f.create_dataset(f"{house.scan}_{vp.vid}", data=data, track_times=False)
        f.attrs["D"] = dim
        f.attrs["recipe"] = RECIPE
        f.attrs["room_weight"] = ROOM_WEIGHT
        f.attrs["noise_std"] = NOISE_STD
        f.attrs["seed"] = seed
        f.attrs["classes"] = json.dumps(sorted(class_vectors))
    os.replace(tmp, path)
