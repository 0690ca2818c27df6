"""Hand-computed checks of the sample world's projection, occlusion and writers."""

from __future__ import annotations

import json
import math

import pytest

from syfis.sample.annotations import reverie_json, viewpoint_annotations
from syfis.sample.camera import project_box
from syfis.sample.floorplan import FloorPlan, Opening, Rect, Region
from syfis.sample.furniture import SceneObject
from syfis.sample.house import House, Viewpoint, scan_id, viewpoint_id

# focal length of a 640×480 view with a 60° vertical field of view: 240 / tan(30°)
FOCAL = 240 / math.tan(math.radians(30))


def test_box_straight_ahead_is_centred_in_the_level_view_of_its_heading():
    # a 0.4 m cube 2 m east (+x, heading 90°) at camera height: level view 12 + 3 = 15
    views = dict(project_box((0.0, 0.0, 1.5), (2.0, 0.0, 1.5), (0.4, 0.4, 0.4)))
    half = FOCAL * 0.2 / 1.8  # the near face is 1.8 m away: ±46.19 px
    assert half == pytest.approx(46.188, abs=1e-3)
    lo, hi = math.floor(320 - half), math.ceil(320 + half)
    assert views[15] == (lo, math.floor(240 - half), hi - lo, math.ceil(240 + half) - math.floor(240 - half))
    assert views[15] == (273, 193, 94, 94)
    # 30° to either side it appears right (view 14, heading 60°) or left (view 16, heading 120°) of centre
    x14, _, w14, _ = views[14]
    x16, _, w16, _ = views[16]
    assert x14 > 320 and x16 + w16 < 320
    column = 320 + FOCAL * math.tan(math.radians(30))  # the cube's centre seen from 30° off-axis
    assert x14 < column < x14 + w14
    # looking down 30°, the cube is cut by the top edge; its lowest near edge is 30° − atan(0.2/1.8)
    # above the optical axis
    bottom = 240 - FOCAL * math.tan(math.radians(30) - math.atan(0.2 / 1.8))
    assert views[3][1] == 0 and views[3][3] == math.ceil(bottom) == 58
    # nothing behind the camera
    assert not {20, 21, 22, 8, 9, 10, 32, 33, 34} & set(views)


def test_box_around_the_camera_is_clipped_not_mirrored():
    # a wall-sized box from 0.5 m in front to 1 m behind the camera fills the front views only
    views = dict(project_box((0.0, 0.0, 1.5), (0.0, 0.25, 1.5), (4.0, 1.5, 3.0)))
    assert views[12] == (0, 0, 640, 480)  # heading 0 (+y), level
    assert 18 in views  # the part behind the camera shows in the view looking back


def _two_rooms() -> tuple[House, Viewpoint, Viewpoint]:
    plan = FloorPlan(width=8.0, south_depth=4.0, corridor_width=0.0, north_depth=0.0)
    plan.regions = [Region(0, "kitchen", 0, Rect(0, 0, 4, 4)), Region(1, "dining room", 0, Rect(4, 0, 8, 4))]
    plan.openings = [Opening(0, "y", 4.0, 3.0, 3.9, (0, 1))]  # a door in the shared wall x = 4, y 3.0–3.9
    objects = [
        SceneObject("0", "cabinet", 1, (4.4, 1.0, 0.5), (0.4, 0.4, 1.0)),
        SceneObject("1", "plant", 1, (5.0, 3.45, 0.5), (0.4, 0.4, 1.0)),
        SceneObject("2", "oven", 0, (1.0, 1.0, 0.45), (0.6, 0.6, 0.9)),
    ]
    behind_wall = Viewpoint(viewpoint_id("x", 0), 3.4, 1.0, 1.5, 0, 0, "room")
    facing_door = Viewpoint(viewpoint_id("x", 1), 3.2, 3.45, 1.5, 0, 0, "room")
    return House("aaaaaaaaaaa", plan, objects, [behind_wall, facing_door]), behind_wall, facing_door


def test_walls_hide_objects_and_doors_let_them_be_seen():
    house, behind_wall, facing_door = _two_rooms()
    ann = viewpoint_annotations(house, behind_wall)
    assert ann["0"]["visible_pos"] == []  # 0.8 m away but behind the wall: listed, never seen
    assert "1" not in ann  # hidden and farther than 1 m: not listed
    assert 12 + 9 in ann["2"]["visible_pos"]  # the oven, 2.1 m west (heading 270°), same room
    seen = viewpoint_annotations(house, facing_door)
    assert 12 + 3 in seen["1"]["visible_pos"]  # through the door, straight east
    x, y, w, h = seen["1"]["bbox2d"][seen["1"]["visible_pos"].index(15)]
    assert x < 320 < x + w
    assert house.plan.line_of_sight(0, (3.2, 3.45), (5.0, 3.45))
    assert not house.plan.line_of_sight(0, (3.4, 1.0), (5.0, 1.0))


def test_reverie_writer_matches_json_dumps():
    objects = {
        "3": {"name": "coffee#table", "visible_pos": [14, 15], "bbox2d": [[1, 2, 3, 4], [5, 6, 7, 8]]},
        "7": {"name": "door", "visible_pos": [], "bbox2d": []},
    }
    vp = viewpoint_id("scan", 4)
    assert reverie_json(vp, objects) == json.dumps({vp: objects}, indent=2)
    assert reverie_json(vp, {}) == json.dumps({vp: {}}, indent=2)


def test_ids_look_like_matterport_ids():
    assert len(scan_id(0, 0)) == 11 and scan_id(0, 0).isalnum() and scan_id(0, 0) != scan_id(0, 1)
    vid = viewpoint_id(scan_id(0, 0), 5)
    assert len(vid) == 32 and int(vid, 16) >= 0


def test_command_line_entry_point(tmp_path, capsys):
    from syfis.sample.__main__ import main

    args = ["--train-houses", "1", "--unseen-houses", "1", "--test-houses", "0", "--paths-per-house", "2"]
    assert main([str(tmp_path / "w"), *args, "--plans"]) == 0
    assert "2 houses" in capsys.readouterr().out
    plans = sorted((tmp_path / "w" / "plans").glob("*.png"))
    assert len(plans) == 2 and plans[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in (tmp_path / "w" / "r2r").iterdir()) == [
        "R2R_train.json",
        "R2R_val_seen.json",
        "R2R_val_unseen.json",
        "split_scans.json",
    ]
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "keep.txt").write_text("x")
    assert main([str(tmp_path / "mine"), *args]) == 1
    assert "not empty" in capsys.readouterr().err and (tmp_path / "mine" / "keep.txt").exists()


def test_impossible_world_sizes_are_refused(tmp_path):
    from syfis.errors import SyfisError
    from syfis.sample import build_sample_world

    with pytest.raises(SyfisError, match="at least one train"):
        build_sample_world(tmp_path / "w", num_train_houses=0)
    with pytest.raises(SyfisError, match="feature_dim"):
        build_sample_world(tmp_path / "w", features=True, feature_dim=0)
    assert not (tmp_path / "w").exists()
    (tmp_path / "file").write_text("x")
    with pytest.raises(SyfisError, match="is a file"):
        build_sample_world(tmp_path / "file")


def test_files_are_laid_out_like_the_real_ones(sample_world, shared_data):
    """Same JSON layout (indentation, separators) as the real files, not just the same schema."""
    import re

    def shape(text: str) -> str:
        return re.sub(r'"[^"]*"|-?\d+(\.\d+)?(e-?\d+)?|true|false', "V", text[:400])[:60]

    real_graph = sorted((shared_data / "connectivity").glob("*_connectivity.json"))[0]
    ours_graph = sample_world.graphs().path_of(sample_world.graphs().scans()[0])
    assert shape(ours_graph.read_text()) == shape(real_graph.read_text())
    for split in ("train", "val_seen", "test"):
        real = (shared_data / "r2r" / f"R2R_{split}.json").read_text()
        assert shape(sample_world.r2r_file(split).read_text()) == shape(real)
    real_fg = (shared_data / "fgr2r" / "FGR2R_val_seen.json").read_text()
    assert shape(sample_world.fgr2r_file("val_seen").read_text()) == shape(real_fg)
    real_bbox = sorted((shared_data / "reverie_bbox").glob("*.json"))[0].read_text()
    ours_bbox = sorted(sample_world.annotations_dir.glob("*.json"))[0].read_text()
    assert shape(ours_bbox)[:20] == shape(real_bbox)[:20]
