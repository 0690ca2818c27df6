"""The ablation sample world (issue 18): per-view room evidence, landmark cues at motion-ambiguous moves,
its size, the landmark ceiling, and the default world left exactly as it was."""

from __future__ import annotations

import hashlib
import json
import math
import re
from pathlib import Path

import h5py
import numpy as np
import pytest

from syfis.errors import SyfisError
from syfis.sample import build_sample_world
from syfis.sample.annotations import house_annotations
from syfis.sample.ceiling import MoveCase, ceiling_shares, move_chunk, world_cases
from syfis.sample.cues import MIN_OBJECT_AREA, OBJECT_MARGIN, SECTOR_HALF_PX, sector_weights
from syfis.sample.episodes import path_instructions
from syfis.sample.house import generate_house
from syfis.sample.instructions import cue_words, path_facts
from syfis.sample.presets import PRESETS, world_preset
from syfis.sample.view_rooms import RAY_STEP, ray_ends, view_room_evidence
from syfis.sample.world import house_evidence
from syfis.world.graph import agent_views

LANDING_WORDS = {"landing": ("stair", "hallway"), "staircase": ("stair",)}
SMALL = dict(num_train_houses=1, num_unseen_houses=1, num_test_houses=1, paths_per_house=4,
             val_seen_paths_per_house=2)


def _world_digest(root: Path) -> str:
    """SHA-256 over every file's path and bytes, the feature file by its arrays and attributes (HDF5's
    container bytes may differ between library versions)."""
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if not p.is_file():
            continue
        h.update(p.relative_to(root).as_posix().encode())
        if p.suffix == ".h5":
            with h5py.File(p, "r") as f:
                for key in sorted(f):
                    h.update(key.encode() + f[key][()].tobytes())
                for key in sorted(f.attrs):
                    h.update(key.encode() + str(f.attrs[key]).encode())
        else:
            h.update(p.read_bytes())
    return h.hexdigest()


def test_default_world_files_are_those_from_before_the_presets(tmp_path):
    # pinned from the generator at commit 419b2bd (before presets existed), features at D = 16
    world = build_sample_world(tmp_path / "w", features=True, feature_dim=16, **SMALL)
    assert "preset" not in json.loads((world.root / "sample_world.json").read_text())
    assert _world_digest(world.root) == "d839bdf8f8b40cf82898734f7660584ec14a28edb3769631c397cfb2b34af558"


# --- the landmark ceiling on hand-made moves -------------------------------------------------------


def test_ceiling_shares_hand_worked():
    cases = [
        # motion decides (LEFT is the target's alone); the detector too
        MoveCase(["LEFT", "FORWARD", "FORWARD"], 0, [0.9, 0.1, 0.2]),
        # ambiguous (two FORWARD); the landmark picks the target among them but not of all three
        MoveCase(["LEFT", "FORWARD", "FORWARD"], 1, [0.9, 0.5, 0.2]),
        # ambiguous; the landmark points at the other FORWARD
        MoveCase(["FORWARD", "FORWARD"], 0, [0.1, 0.3]),
        # ambiguous; nothing named
        MoveCase(["RIGHT", "RIGHT", "UP", "RIGHT"], 3, None),
    ]
    s = ceiling_shares(cases)
    assert s["moves"] == 4
    assert s["motion"] == 0.25  # case 1
    assert s["detector"] == 0.25  # case 1 only (case 2's target loses to the LEFT candidate)
    assert s["chance"] == round((1 / 3 + 1 / 3 + 1 / 2 + 1 / 4) / 4, 4)
    assert s["both"] == 0.5  # cases 1 and 2
    assert s["both_chance"] == round((1 + 1 / 2 + 1 / 2 + 1 / 3) / 4, 4)
    assert s["named"] == 0.75
    assert s["detector_when_named"] == round(1 / 3, 4)
    assert s["chance_when_named"] == round((1 / 3 + 1 / 3 + 1 / 2) / 3, 4)
    assert s["ambiguous"] == 0.75
    assert s["ambiguous_named"] == round(2 / 3, 4)
    assert s["ambiguous_decided"] == round(1 / 3, 4)


def test_ceiling_ties_do_not_decide_and_empty_is_an_error():
    s = ceiling_shares([MoveCase(["FORWARD", "FORWARD"], 0, [0.5, 0.5])])
    assert s["detector"] == 0.0 and s["both"] == 0.0
    with pytest.raises(SyfisError, match="no moves"):
        ceiling_shares([])


def test_move_chunk_maps_moves_to_fg_chunks():
    # a 5-viewpoint path (4 moves): chunks [1,3] (moves 0, 1), [3,5] (moves 2, 3), the stop [5,5]
    chunks = [(1, 3), (3, 5), (5, 5)]
    assert [move_chunk(chunks, k) for k in range(4)] == [0, 0, 1, 1]


# --- per-view rooms and sector weights ------------------------------------------------------------


def test_ray_reaches_the_wall_of_a_closed_room():
    house = generate_house(0, 0)
    plan = house.plan
    for vp in house.viewpoints:
        region = house.region_of(vp)
        if vp.kind != "room" or region.kind in ("hallway", "staircase", "landing"):
            continue
        r = region.rect
        reach = ray_ends(house, vp)  # (12, rays); the middle ray of column 0 looks along +y
        wall = r.y1 - vp.y
        # blocked by the room's north wall unless a door or passage lies ahead
        opening = any(o.floor == vp.floor and o.axis == "x" and abs(o.at - r.y1) < 1e-6
                      and o.lo <= vp.x <= o.hi for o in plan.openings)
        if not opening:
            assert wall - RAY_STEP <= reach[0, reach.shape[1] // 2] <= wall
            return
    pytest.fail("no room viewpoint faces a closed wall")


def test_ablation_room_evidence_differs_across_views():
    house = generate_house(0, 0, one_edge_per_view=True)
    doors = [vp for vp in house.viewpoints if vp.kind == "door" and vp.included]
    assert doors
    for vp in doors:
        evidence = view_room_evidence(house, vp)
        assert all(abs(sum(e.values()) - 1.0) < 1e-9 for e in evidence)
        dominant = {max(e, key=e.get) for e in evidence[12:24]}
        assert len(dominant) >= 2, f"a doorway sees two rooms, got {dominant}"
    # in the features: the room part of the level views varies with the view in the ablation world
    # and is the same in all views in the default world
    from syfis.sample.features import unit_vector, view_features

    ann = house_annotations(house, world_preset("ablation").annotation_range)
    ev = house_evidence(house, ann)
    vp = doors[0]
    kinds = sorted({k for e in ev.rooms[vp.vid] for k in e})
    rooms = np.stack([unit_vector(0, "room", k, 256) for k in kinds])
    abl = view_features(house, ann, vp.vid, 0, 256, {}, ev, room_weight=0.5, noise_std=0.0) @ rooms.T
    default = view_features(house, ann, vp.vid, 0, 256, {}, noise_std=0.0) @ rooms.T
    assert np.ptp(abl[12:24].argmax(axis=1)) > 0
    assert np.allclose(default - default[0], 0.0, atol=0.3 * 0.2)  # objects add a little, rooms nothing


def test_sector_weights_hand_worked():
    centre, half = 320, SECTOR_HALF_PX
    ann = {
        "1": {"name": "sofa", "visible_pos": [12, 13], "bbox2d": [[0, 0, 640, 480], [0, 0, centre, 240]]},
        "2": {"name": "sofa", "visible_pos": [12], "bbox2d": [[int(centre), 0, 40, 480]]},
    }
    w = sector_weights(ann)
    assert w[12]["sofa"] == 1.0  # the whole image, capped at 1 with the second box
    assert w[13]["sofa"] == pytest.approx((centre - (centre - half)) * 240 / (2 * half * 480))
    assert w[0] == {}


# --- the ablation world --------------------------------------------------------------------------


def test_ablation_preset_counts():
    p = PRESETS["ablation"]
    assert p.num_unseen_houses >= 10 and p.num_unseen_houses * p.paths_per_house * 3 >= 1000
    assert p.num_train_houses * p.paths_per_house > 3 * PRESETS["default"].num_train_houses * 40
    with pytest.raises(SyfisError, match="unknown sample-world preset"):
        world_preset("huge")


@pytest.fixture(scope="module")
def small_ablation(tmp_path_factory):
    root = tmp_path_factory.mktemp("abl") / "w"
    return build_sample_world(root, preset="ablation", features=True, feature_dim=64,
                              num_train_houses=2, num_unseen_houses=1, num_test_houses=0,
                              paths_per_house=12, val_seen_paths_per_house=2)


def test_ablation_world_writes_its_preset_and_unseen_counts(small_ablation):
    marker = json.loads((small_ablation.root / "sample_world.json").read_text())
    assert marker["preset"] == "ablation"
    unseen = json.loads(small_ablation.r2r_file("val_unseen").read_text())
    assert len(unseen) == 12 and all(len(r["instructions"]) == 3 for r in unseen)
    with h5py.File(small_ablation.root / "features" / "sample_features.h5") as f:
        assert f.attrs["view_evidence"] == "sector" and f.attrs["noise_std"] == 0.03


def test_cued_moves_name_a_landmark_seen_toward_the_target(small_ablation):
    seed, reach = 0, world_preset("ablation").annotation_range
    records = json.loads(small_ablation.r2r_file("train").read_text())
    houses = {h.scan: h for h in (generate_house(seed, i, True) for i in range(2))}
    evidence = {s: house_evidence(h, house_annotations(h, reach)) for s, h in houses.items()}
    cued = dropped_turns = turns = 0
    for rec in records:
        house, ev = houses[rec["scan"]], evidence[rec["scan"]]
        graph = small_ablation.graphs()[rec["scan"]]
        facts = path_facts(house, graph, rec["path"], rec["heading"], ev)
        views = agent_views(graph, rec["path"], rec["heading"])
        for ins in path_instructions(house, graph, rec["path"], rec["heading"], rec["path_id"], seed, ev):
            for k, options in facts.cues.items():
                cued += 1
                chunk = move_chunk(ins.chunks, k)
                cue = ins.named[chunk]
                # worded as the cue, or by the stretch's own action when that heads for it ("enter the
                # kitchen"; the landing is "the top of the stairs" or the upstairs "hallway")
                words = {cue_words(cue), cue.name, *LANDING_WORDS.get(cue.name, ())}
                assert cue in options and any(w in ins.sub_texts[chunk] for w in words), ins.sub_texts[chunk]
                cands = graph.candidates(rec["path"][k])
                target = next(i for i, c in enumerate(cands) if c.viewpoint == rec["path"][k + 1])
                tv = cands[target].point_id
                if cue.kind == "object":
                    area = ev.objects[rec["path"][k]][tv][cue.name]
                    assert area >= MIN_OBJECT_AREA
                    seen = ev.objects[rec["path"][k]]
                    assert all(area - seen[c.point_id].get(cue.name, 0.0) >= OBJECT_MARGIN
                               for i, c in enumerate(cands) if i != target)
                if abs(cands[target].rel_heading(views[k])) > math.radians(30):
                    turns += 1
                    dropped_turns += not re.search(r"left|right|around|u-turn", ins.sub_texts[chunk])
    assert cued > 20
    assert 0 < dropped_turns < turns  # sometimes without the turn word


def test_ablation_landmarks_decide_most_ambiguous_moves(small_ablation):
    s = ceiling_shares(world_cases(small_ablation.root, "val_unseen"))
    assert s["ambiguous_decided"] > 0.5
    assert s["both"] > s["both_chance"] + 0.1


def test_cli_makes_the_ablation_world(tmp_path, monkeypatch):
    from dataclasses import replace

    from syfis.cli.common import open_data_dir
    from syfis.sample.__main__ import main

    args = ["--train-houses", "1", "--unseen-houses", "1", "--test-houses", "0", "--paths-per-house", "2"]
    assert main([str(tmp_path / "w"), "--preset", "ablation", *args]) == 0
    assert json.loads((tmp_path / "w" / "sample_world.json").read_text())["preset"] == "ablation"
    # --data-dir sample:ablation: the preset's cached world (a tiny stand-in for the real preset here)
    monkeypatch.setenv("SYFIS_CACHE", str(tmp_path / "cache"))
    tiny = replace(PRESETS["ablation"], num_train_houses=1, num_unseen_houses=1, num_test_houses=0,
                   paths_per_house=2, val_seen_paths_per_house=1)
    monkeypatch.setitem(PRESETS, "ablation", tiny)
    data = open_data_dir(Path("sample:ablation"))
    assert data.root.name.startswith("sample-world-ablation-v")
    assert json.loads((data.root / "sample_world.json").read_text())["num_train_houses"] == 1
    with pytest.raises(SyfisError, match="unknown sample-world preset"):
        open_data_dir(Path("sample:huge"))
