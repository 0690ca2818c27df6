"""Per-view visual features of the sample world, consistent with its annotations.

Every object class and every room type has a fixed random unit vector (seeded). The feature of view
``ix`` at a viewpoint is

    f = Σ_objects (box area / image area) · v_class  +  ROOM_WEIGHT · v_room  +  N(0, NOISE_STD²)

over the objects annotated as visible in that view, so a model can learn what a view shows, but only
from noisy, mixed evidence. In the default world ``v_room`` is the camera's room, the same in all 36
views. The ablation world (``evidence`` given) describes each view by its own 30° sector: an object class
weighs the share of the sector its boxes cover (:func:`syfis.sample.cues.sector_weights`) and the room
term mixes the rooms the sector looks into, ``Σ_rooms share(view, room) · v_room``
(:mod:`syfis.sample.view_rooms`), with its own ``room_weight``.
Written as HDF5, one ``(36, D)`` float32 dataset per ``"{scan}_{viewpoint}"``
(the HAMT / DUET convention); the recipe, ``D`` and the class list are stored in the file's attributes.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from syfis.runtime.determinism import stable_seed
from syfis.sample.camera import HEIGHT, WIDTH
from syfis.sample.cues import ViewEvidence
from syfis.sample.house import House
from syfis.world import geometry

ROOM_WEIGHT = 0.3
NOISE_STD = 0.05
RECIPE = (
    "f = sum over visible objects of (bbox area / image area) * class_vector[name] "
    "+ room_weight * room_vector[room type] + normal(0, noise_std); vectors are seeded unit vectors"
)
SECTOR_RECIPE = (
    "f = sum over classes of (share of the view's middle 30 degrees its boxes cover) * class_vector[name] "
    "+ room_weight * sum over room types of (share of the sector's rays ending there) * room_vector[type] "
    "+ normal(0, noise_std); vectors are seeded unit vectors"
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
    evidence: ViewEvidence | None = None,
    room_weight: float = ROOM_WEIGHT,
    noise_std: float = NOISE_STD,
) -> np.ndarray:
    """(36, dim) features of one viewpoint; with ``evidence`` (the ablation world) each view's sector."""
    vp = house.by_id()[vid]
    feats = np.zeros((geometry.NUM_VIEWS, dim), dtype=np.float64)
    if evidence is None:
        for rec in annotations[vid].values():
            vec = class_vectors.setdefault(rec["name"], unit_vector(seed, "class", rec["name"], dim))
            for ix, (_, _, w, h) in zip(rec["visible_pos"], rec["bbox2d"], strict=True):
                feats[ix] += (w * h) / (WIDTH * HEIGHT) * vec
        feats += room_weight * unit_vector(seed, "room", house.region_of(vp).kind, dim)
    else:
        for rec in annotations[vid].values():  # every annotated class is listed, seen in the sector or not
            class_vectors.setdefault(rec["name"], unit_vector(seed, "class", rec["name"], dim))
        for ix, (objects, rooms) in enumerate(zip(evidence.objects[vid], evidence.rooms[vid], strict=True)):
            for name, weight in sorted(objects.items()):
                feats[ix] += weight * class_vectors[name]
            for kind, share in sorted(rooms.items()):
                feats[ix] += room_weight * share * unit_vector(seed, "room", kind, dim)
    noise = np.random.default_rng(stable_seed("syfis-sample-noise", seed, house.scan, vid))
    feats += noise.normal(0.0, noise_std, size=feats.shape)
    return feats.astype(np.float32)


def write_features(
    path: Path,
    houses: list[House],
    annotations: dict[str, dict[str, dict]],
    seed: int,
    dim: int,
    evidence: dict[str, ViewEvidence] | None = None,
    room_weight: float = ROOM_WEIGHT,
    noise_std: float = NOISE_STD,
) -> None:
    """The features file; ``evidence`` (per scan) for the ablation world's sector features."""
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
                    data = view_features(
                        house, annotations[house.scan], vp.vid, seed, dim, class_vectors,
                        None if evidence is None else evidence[house.scan], room_weight, noise_std,
                    )
                    f.create_dataset(f"{house.scan}_{vp.vid}", data=data, track_times=False)
        f.attrs["D"] = dim
        f.attrs["recipe"] = RECIPE if evidence is None else SECTOR_RECIPE
        f.attrs["room_weight"] = room_weight
        f.attrs["noise_std"] = noise_std
        f.attrs["seed"] = seed
        f.attrs["classes"] = json.dumps(sorted(class_vectors))
        if evidence is not None:  # only then: the default world's file stays as it was
            f.attrs["view_evidence"] = "sector"
    os.replace(tmp, path)
