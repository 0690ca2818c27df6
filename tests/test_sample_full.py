"""The sample world's optional parts (view images, per-view features) and the cached default world."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from syfis.data.datadir import DataDir
from syfis.sample import world as world_module
from syfis.sample.features import ROOM_WEIGHT, unit_vector
from syfis.sample.house import generate_house
from syfis.sample.render import class_colour
from syfis.world.views import view_image_path


def _first_house(world: DataDir):
    house = generate_house(0, 0)
    assert house.scan == json.loads((world.root / "r2r" / "split_scans.json").read_text())["train"][0]
    return house


def test_every_included_viewpoint_has_36_view_images(sample_world_full):
    from PIL import Image

    world = sample_world_full
    assert world.views_dirs() == [world.root / "views"]
    graphs = world.graphs()
    for scan in graphs.scans():
        for vp in graphs[scan].viewpoints:
            for ix in (0, 17, 35):
                path = view_image_path(world.views_dirs()[0], scan, vp, ix)
                assert path is not None and path.suffix == ".png"
            assert len(list((world.root / "views" / scan / vp).glob("*.png"))) == 36
    with Image.open(path) as img:
        assert img.size == (640, 480) and img.convert("RGB").mode == "RGB"


def test_images_show_the_annotated_objects(sample_world_full):
    """The nearest object of a view covers its box centre in that object's class colour."""
    from PIL import Image

    world = sample_world_full
    house = _first_house(world)
    objects = {o.oid: o for o in house.objects}
    checked = 0
    for vp in [v for v in house.viewpoints if v.included][:20]:
        ann = json.loads((world.annotations_dir / f"{house.scan}_{vp.vid}.json").read_text())[vp.vid]
        per_view: dict[int, list] = {}
        for oid, rec in ann.items():
            for ix, box in zip(rec["visible_pos"], rec["bbox2d"], strict=True):
                per_view.setdefault(ix, []).append(
                    (math.dist(objects[oid].center, vp.position), rec["name"], box)
                )
        for ix, items in sorted(per_view.items())[:4]:
            _, name, (x, y, w, h) = min(items)
            with Image.open(world.root / "views" / house.scan / vp.vid / f"{ix}.png") as img:
                assert img.convert("RGB").getpixel((x + w // 2, y + h // 2)) == class_colour(name)
            checked += 1
        empty = sorted(set(range(36)) - set(per_view))
        if empty:
            with Image.open(world.root / "views" / house.scan / vp.vid / f"{empty[0]}.png") as img:
                assert len(img.convert("RGB").getcolors()) <= 3  # walls, floor, ceiling only
    assert checked > 20


def test_features_follow_the_recipe_and_are_learnable(sample_world_full):
    from syfis.features.stores import open_features

    world = sample_world_full
    path = world.features_dir / "sample_features.h5"
    store = open_features(path)
    graphs = world.graphs()
    keys = {f"{scan}_{vp}" for scan in graphs.scans() for vp in graphs[scan].viewpoints}
    assert set(store.keys()) == keys
    import h5py

    with h5py.File(path, "r") as f:
        assert int(f.attrs["D"]) == 512 and "class_vector" in f.attrs["recipe"]
        classes = json.loads(f.attrs["classes"])
    vectors = np.stack([unit_vector(0, "class", c, 512) for c in classes])
    house = _first_house(world)
    hits = total = 0
    for vp in [v for v in house.viewpoints if v.included]:
        feats = store.get(house.scan, vp.vid)
        assert feats.shape == (36, 512) and feats.dtype == np.float32
        ann = json.loads((world.annotations_dir / f"{house.scan}_{vp.vid}.json").read_text())[vp.vid]
        area = np.zeros((36, len(classes)))
        for rec in ann.values():
            for ix, (_, _, w, h) in zip(rec["visible_pos"], rec["bbox2d"], strict=True):
                area[ix, classes.index(rec["name"])] += w * h / (640 * 480)
        room = unit_vector(0, "room", house.region_of(vp).kind, 512)
        # the part of the feature the annotations explain, and the noise left over (σ = 0.05)
        residual = feats - area @ vectors - ROOM_WEIGHT * room
        assert residual.std() == pytest.approx(0.05, rel=0.1)
        for ix in range(36):
            if area[ix].max() > 0.25:  # one object dominates the view: the nearest class vector names it
                hits += int(np.argmax(vectors @ feats[ix]) == np.argmax(area[ix]))
                total += 1
    assert total > 20 and hits / total > 0.8


def test_default_world_is_built_once_and_rebuilt_when_its_config_changes(tmp_path, monkeypatch):
    monkeypatch.setenv("SYFIS_CACHE", str(tmp_path / "cache"))
    small = world_module.SampleWorldConfig(
        num_train_houses=1,
        num_unseen_houses=1,
        num_test_houses=1,
        paths_per_house=4,
        val_seen_paths_per_house=2,
    )
    monkeypatch.setattr(world_module, "DEFAULT_CONFIG", small)
    first = world_module.default_sample_world()
    assert first.root == tmp_path / "cache" / f"sample-world-v{world_module.SAMPLE_WORLD_VERSION}"
    marker = first.root / world_module.MARKER
    stamp = marker.stat().st_mtime_ns
    again = world_module.default_sample_world()
    assert again.root == first.root and marker.stat().st_mtime_ns == stamp
    assert [p.name for p in (tmp_path / "cache").iterdir()] == [first.root.name]  # no temp folders left
    # a different config (here: another seed) is noticed and the world rebuilt in place
    monkeypatch.setattr(
        world_module,
        "DEFAULT_CONFIG",
        world_module.SampleWorldConfig(
            seed=1,
            num_train_houses=1,
            num_unseen_houses=1,
            num_test_houses=1,
            paths_per_house=4,
            val_seen_paths_per_house=2,
        ),
    )
    rebuilt = world_module.default_sample_world()
    assert rebuilt.root == first.root and json.loads(marker.read_text())["seed"] == 1
    assert sorted(os.listdir(tmp_path / "cache")) == [first.root.name]
