"""The sample world: real formats, real readers, true geometry, determinism."""

from __future__ import annotations

import json
import math
import re

import pytest

from syfis.errors import ProblemSink, SyfisError
from syfis.sample import build_sample_world
from syfis.sample.house import generate_house
from syfis.sample.instructions import lemma_tokens, move_category
from syfis.world import geometry
from syfis.world.episodes import check_episodes_against_graphs, read_episodes, read_fgr2r
from syfis.world.graph import agent_views, load_graph

HEX32 = re.compile(r"^[0-9a-f]{32}$")
SCAN = re.compile(r"^[0-9A-Za-z]{11}$")


def _episodes(world, split):
    return read_episodes(world.r2r_file(split))


def test_graphs_pass_the_real_reader(sample_world):
    scans = sample_world.graphs().scans()
    assert len(scans) == 13
    listed = (sample_world.connectivity_dir / "scans.txt").read_text().split("\n")
    assert sorted(listed) == scans
    for scan in scans:
        assert SCAN.match(scan)
        sink = ProblemSink(strict=False)
        graph = load_graph(sample_world.graphs().path_of(scan), sink)
        assert len(sink) == 0 and graph is not None
        records = json.loads(sample_world.graphs().path_of(scan).read_text())
        assert any(not r["included"] for r in records), "real scans have a few excluded sweeps"
        n = len(records)
        for i, r in enumerate(records):
            assert HEX32.match(r["image_id"])
            assert len(r["pose"]) == 16 and r["pose"][12:] == [0, 0, 0, 1]
            # camera stands ~1.5 m above a floor at 0 m, 3 m or on the flight in between
            assert 1.4 < r["height"] < 1.6 and -0.01 <= r["pose"][11] - r["height"] <= 3.01
            for j in range(n):
                assert r["unobstructed"][j] == records[j]["unobstructed"][i]
                assert r["visible"][j] == records[j]["visible"][i]
                assert not r["unobstructed"][j] or r["visible"][j]
        # the navigable part of every house is one connected graph with Matterport-like edge lengths
        lengths = [graph.edge_length(a, b) for a in graph.viewpoints for b in graph.neighbors[a]]
        assert min(lengths) >= 0.5 and max(lengths) <= 3.5 and 1.5 < sum(lengths) / len(lengths) < 3.0
        first = graph.viewpoints[0]
        assert all(math.isfinite(d) for d in (graph.distance(first, vp) for vp in graph.viewpoints))


def test_episodes_pass_the_real_readers(sample_world):
    graphs = sample_world.graphs()
    assert sample_world.splits() == ["train", "val_seen", "val_unseen", "test"]
    counts = {}
    for split in sample_world.splits():
        sink = ProblemSink(strict=False)
        episodes = read_episodes(sample_world.r2r_file(split), sink)
        check_episodes_against_graphs(episodes, graphs, sample_world.r2r_file(split), sink)
        assert len(sink) == 0, sink.problems[:3]
        counts[split] = len(episodes)
        assert all(len(ep.instructions) == 3 for ep in episodes)
    assert counts == {"train": 320, "val_seen": 64, "val_unseen": 120, "test": 80}
    ids = [ep.path_id for split in sample_world.splits() for ep in _episodes(sample_world, split)]
    assert len(ids) == len(set(ids))
    for split in ("train", "val_seen"):
        fg, problems = read_fgr2r(sample_world.fgr2r_file(split))
        assert problems == [] and len(fg) == counts[split]


def test_test_split_holds_only_start_viewpoints(sample_world):
    raw = json.loads(sample_world.r2r_file("test").read_text())
    assert raw and all(len(r["path"]) == 1 and "distance" not in r for r in raw)
    assert all(set(r) == {"scan", "path_id", "path", "heading", "instructions"} for r in raw)


def test_splits_seen_and_unseen_houses(sample_world):
    split_scans = json.loads((sample_world.root / "r2r" / "split_scans.json").read_text())
    train = set(split_scans["train"])
    assert set(split_scans["val_seen"]) == train
    assert not train & set(split_scans["val_unseen"]) and not train & set(split_scans["test"])
    assert not set(split_scans["val_unseen"]) & set(split_scans["test"])
    for split, scans in split_scans.items():
        assert {ep.scan for ep in _episodes(sample_world, split)} <= set(scans)
    train_pairs = {(ep.path[0], ep.path[-1]) for ep in _episodes(sample_world, "train")}
    assert not train_pairs & {(ep.path[0], ep.path[-1]) for ep in _episodes(sample_world, "val_seen")}


def test_paths_are_shortest_paths_of_4_to_7_moves(sample_world):
    graphs = sample_world.graphs()
    for split in ("train", "val_seen", "val_unseen"):
        for ep in _episodes(sample_world, split):
            graph = graphs[ep.scan]
            assert 4 <= len(ep.path) - 1 <= 7
            assert all(graph.has_edge(a, b) for a, b in zip(ep.path, ep.path[1:], strict=False))
            assert graph.shortest_path(ep.path[0], ep.path[-1]) == ep.path
            assert ep.distance == pytest.approx(graph.path_length(ep.path), abs=0.005)
            assert ep.distance == pytest.approx(graph.distance(ep.path[0], ep.path[-1]), abs=0.005)
            assert 0 <= ep.heading < 2 * math.pi


def test_stairs_give_up_and_down_moves(sample_world):
    graphs = sample_world.graphs()
    elevations = []
    for ep in _episodes(sample_world, "train"):
        graph = graphs[ep.scan]
        elevations += [graph.candidate(a, b).elevation for a, b in zip(ep.path, ep.path[1:], strict=False)]
    up = [e for e in elevations if e >= math.radians(30)]
    down = [e for e in elevations if e <= -math.radians(30)]
    assert len(up) >= 20 and len(down) >= 20
    # stairs are steep but walkable; everything else is nearly level
    assert max(abs(e) for e in elevations) < math.radians(40)
    assert all(abs(e) < math.radians(15) for e in elevations if abs(e) < math.radians(30))


def test_instructions_follow_the_geometry(sample_world):
    """The words of the first sub-instruction match the first move's turn; stair chunks say up/down."""
    graphs = sample_world.graphs()
    fg, _ = read_fgr2r(sample_world.fgr2r_file("train"))
    checked_turns = 0
    for ep in fg:
        graph = graphs[ep.scan]
        views = agent_views(graph, ep.path, ep.heading)
        cats = []
        rels = []
        for k, (a, b) in enumerate(zip(ep.path, ep.path[1:], strict=False)):
            cand = graph.candidate(a, b)
            rels.append(cand.rel_heading(views[k]))
            cats.append(move_category(rels[-1], cand.elevation))
        for subs, chunks in zip(ep.sub_instructions, ep.chunks, strict=True):
            first = subs[0]
            if cats[0] in ("LEFT", "RIGHT", "FORWARD"):
                around = abs(rels[0]) > math.radians(135)
                assert ("around" in first or "u-turn" in first) == around
                if not around:
                    assert ("left" in first) == (cats[0] == "LEFT")
                    assert ("right" in first) == (cats[0] == "RIGHT")
                    checked_turns += 1
            for tokens, (start, end) in zip(subs, chunks, strict=True):
                moves = cats[start:end]
                if moves and all(c == "UP" for c in moves):
                    assert {"up", "upstairs", "climb"} & set(tokens), tokens
                if moves and all(c == "DOWN" for c in moves):
                    assert {"down", "downstairs", "descend"} & set(tokens), tokens
    assert checked_turns > 500


def test_fgr2r_chunks_tile_the_path(sample_world):
    r2r = {ep.path_id: ep for ep in _episodes(sample_world, "train")}
    fg, _ = read_fgr2r(sample_world.fgr2r_file("train"))
    raw = json.loads(sample_world.fgr2r_file("train").read_text())
    assert all(isinstance(r["new_instructions"], str) for r in raw)
    for ep in fg:
        assert ep.instructions == r2r[ep.path_id].instructions and ep.path == r2r[ep.path_id].path
        n = len(ep.path)
        for text, subs, chunks in zip(ep.instructions, ep.sub_instructions, ep.chunks, strict=True):
            assert len(subs) == len(chunks) >= 1
            assert chunks[0][0] == 0 and chunks[-1][1] == n - 1
            for (_, end), (start, _) in zip(chunks, chunks[1:], strict=False):
                assert start == end  # neighbouring chunks share their boundary viewpoint
            # the sub-instructions are the instruction's own (lemmatised) words, in order
            assert [t for sub in subs for t in sub] == lemma_tokens(text)
            assert all(t == t.lower() for sub in subs for t in sub)


def test_three_instructions_differ(sample_world):
    episodes = _episodes(sample_world, "train")
    distinct = sum(len(set(ep.instructions)) == 3 for ep in episodes)
    assert distinct > 0.9 * len(episodes)
    words = {w for ep in episodes for ins in ep.instructions for w in re.findall(r"[a-z]+", ins.lower())}
    assert {
        "left",
        "right",
        "up",
        "down",
        "stairs",
        "past",
        "stop",
        "exit",
        "enter",
        "kitchen",
        "bedroom",
    } <= words


def test_annotations_in_reverie_format(sample_world):
    graphs = sample_world.graphs()
    files = sorted(sample_world.annotations_dir.glob("*.json"))
    included = sum(len(graphs[s].viewpoints) for s in graphs.scans())
    assert len(files) == included
    hidden = shown = 0
    names = set()
    for f in files:
        data = json.loads(f.read_text())
        scan, vp = f.stem.split("_")
        assert list(data) == [vp] and vp in graphs[scan]
        for oid, obj in data[vp].items():
            assert oid.isdigit() and obj["name"] == obj["name"].lower()
            names.add(obj["name"])
            assert len(obj["visible_pos"]) == len(obj["bbox2d"])
            assert obj["visible_pos"] == sorted(obj["visible_pos"])
            hidden += not obj["visible_pos"]
            shown += bool(obj["visible_pos"])
            for ix, (x, y, w, h) in zip(obj["visible_pos"], obj["bbox2d"], strict=True):
                assert 0 <= ix < 36 and w >= 2 and h >= 2
                assert x >= 0 and x + w <= 640 and y >= 0 and y + h <= 480
    assert {
        "oven",
        "sink",
        "refrigerator",
        "bed",
        "lamp",
        "sofa",
        "tv",
        "fireplace",
        "toilet",
        "shower",
        "stair",
        "railing",
        "painting",
        "plant",
        "door",
        "coffee#table",
    } <= names
    assert 0.05 < hidden / (hidden + shown) < 0.5


def test_annotations_from_regenerated_houses_point_at_the_objects(sample_world):
    """A level view's box of an object contains the pixel column of the object's centre."""
    scans = json.loads((sample_world.root / "r2r" / "split_scans.json").read_text())["train"]
    house = generate_house(0, 0)
    assert house.scan == scans[0]
    objects = {o.oid: o for o in house.objects}
    checked = 0
    for vp in house.viewpoints[:25]:
        data = json.loads((sample_world.annotations_dir / f"{house.scan}_{vp.vid}.json").read_text())
        for oid, rec in data[vp.vid].items():
            obj = objects[oid]
            assert obj.name == rec["name"]
            dx, dy = obj.center[0] - vp.x, obj.center[1] - vp.y
            for ix, (x, _, w, _) in zip(rec["visible_pos"], rec["bbox2d"], strict=True):
                rel = geometry.wrap_angle(geometry.heading_of(dx, dy) - geometry.view_heading(ix))
                if 12 <= ix < 24 and abs(rel) < math.radians(30) and math.hypot(dx, dy) > 1.0:
                    column = 320 + 240 / math.tan(math.radians(30)) * math.tan(rel)
                    assert x - 1 <= column <= x + w + 1
                    checked += 1
    assert checked > 20


def test_same_seed_gives_byte_identical_files(tmp_path):
    small = dict(
        num_train_houses=1,
        num_unseen_houses=1,
        num_test_houses=1,
        paths_per_house=6,
        val_seen_paths_per_house=2,
        features=True,
        feature_dim=8,
    )
    a = build_sample_world(tmp_path / "a", seed=3, **small).root
    b = build_sample_world(tmp_path / "b", seed=3, **small).root
    c = build_sample_world(tmp_path / "c", seed=4, **small).root
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files_a == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert all((a / p).read_bytes() == (b / p).read_bytes() for p in files_a)
    assert any(p.suffix == ".h5" for p in files_a)
    assert (a / "r2r" / "R2R_train.json").read_bytes() != (c / "r2r" / "R2R_train.json").read_bytes()
    # rebuilding over an earlier sample world replaces it; a foreign folder is refused
    build_sample_world(a, seed=3, **small)
    assert all((a / p).read_bytes() == (b / p).read_bytes() for p in files_a)
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "notes.txt").write_text("mine")
    with pytest.raises(SyfisError, match="not empty"):
        build_sample_world(tmp_path / "foreign", **small)
