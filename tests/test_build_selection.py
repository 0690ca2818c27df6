"""The default landmark rule (issue 25, docs/build.md "Landmark tiers") on a hand-made world, and on the
sample world end to end: a row for every step, tiers counted, stairs said with up/down, motion-only texts."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
from conftest import run_cli

from syfis.builder import selection
from syfis.builder.keyed import keyed_sets
from syfis.builder.world import GraphIndex
from syfis.landmarks.canonical import load_canonical
from syfis.world.geometry import NUM_VIEWS
from syfis.world.graph import NavGraph


def _world() -> NavGraph:
    """A at the origin; B north (view 12, level), C east 1.2 m up (view 27), D south 1 m down (view 6),
    E west (view 21, level)."""
    ids = ["A", "B", "C", "D", "E"]
    pos = np.array([[0, 0, 1.5], [0, 2, 1.5], [2, 0, 2.7], [0, -2, 0.5], [-2, 0, 1.5]], dtype=float)
    nbs = {"A": ["B", "C", "D", "E"], "B": ["A"], "C": ["A"], "D": ["A"], "E": ["A"]}
    return NavGraph("s", ids, pos, nbs)


TABLE = {
    ("s", "A", 12): (("couch", "picture", "lamp"), (0.6, 0.3, 0.1)),  # towards B
    ("s", "A", 27): (("stair",), (0.8,)),  # towards C (canonical: stairs)
    ("s", "A", 6): ((), ()),  # towards D
    ("s", "A", 21): (("sofa",), (0.9,)),  # towards E: sofa, the group of couch
    ("s", "A", 14): ((), ()),
    ("s", "E", 21): (("window",), (0.5,)),  # ahead, at E, looking west
    ("s", "B", 18): (("stove",), (0.7,)),  # the kitchen
    ("s", "E", 3): (("bed",), (0.7,)),  # the bedroom
}


class _Rooms:
    """A stand-in room map: a stove says kitchen, a bed says bedroom."""

    def infer(self, weights):
        return "kitchen" if "stove" in weights else "bedroom" if "bed" in weights else None

    def name(self, room):
        return room


def _select(rooms):
    graph = _world()
    index = GraphIndex({"s": graph})
    canon = load_canonical()
    vocab = selection.Vocabularies(canon, rooms, {"lamp": 0.5, "picture": 0.1})
    lookup = selection.CanonicalLookup(lambda *v: TABLE.get(v), canon)
    a = graph.index["A"]
    set_keys = np.array([a * NUM_VIEWS + v for v in (12, 27, 6, 21, 13, 14)])
    base = keyed_sets(set_keys, index, lookup, "top1", canon.group, vocab.salience)
    edges = np.arange(4)  # A's candidates B, C, D, E in connectivity order
    chosen = selection.select(base, index, edges, lookup, vocab, up=100, down=200)
    k = chosen.keyed

    def row(key):
        i = int(k.rows_of(np.array([key]))[0])
        hard = [k.labels[x] for x in k.hard_flat[k.hard_start[i]: k.hard_start[i] + k.hard_size[i]]]
        easy = [k.labels[x] for x in k.easy_flat[k.easy_start[i]: k.easy_start[i] + k.easy_size[i]]]
        return (selection.TIERS[chosen.tier[i]], k.labels[k.positive[i]], not k.fallback[i], hard, easy,
                int(chosen.category[i]), selection.MOTION_REASONS[chosen.motion_reason[i]])

    stop = len(index.edge_src) + a * NUM_VIEWS
    return row, stop


def test_tiers_without_rooms():
    row, stop = _select(rooms=None)
    # A -> B: T ∖ O by group = picture, lamp (couch is a sofa, seen towards E); lamp is more nameable.
    assert row(0) == ("target", "lamp", True, ["couch"], ["stairs"], -1, "")
    # A -> C climbs 1.2 m, no other candidate climbs: distinctive stairs, category forced to UP.
    assert row(1)[:3] == ("stairs", "stairs", True) and row(1)[5] == 100
    # A -> D descends 1 m: DOWN.
    assert row(2)[:3] == ("stairs", "stairs", True) and row(2)[5] == 200
    # A -> E: the sofa is also towards B (couch): nothing distinctive in T; ahead at E, a window.
    assert row(3)[:3] == ("beside", "window", True)
    # STOP looking along view 13 (never detected) and 14 (detected, empty): the motion alone.
    assert row(stop + 13) == ("motion_only", "", False, [], [], -1, "target_view_not_detected")
    assert row(stop + 14) == ("motion_only", "", False, [], [], -1, "target_view_has_no_landmarks")


def test_rooms_entered_and_at_stop():
    row, stop = _select(rooms=_Rooms())
    # B is a kitchen, E a bedroom; A has no evidence and its neighbours disagree: unknown.
    # A -> B enters the kitchen and no other candidate's room is one: the room tier, the bedroom an easy
    # negative after O ∖ T; couch stays hard (T ∩ O by group).
    assert row(0) == ("room", "kitchen", True, ["couch"], ["stairs", "bedroom"], -1, "")
    assert row(3)[:3] == ("room", "bedroom", True)
    assert row(1)[0] == "stairs"  # a climb outranks a room
    assert row(stop + 14)[0] == "motion_only"  # the room at A is unknown


def test_stairs_threshold_is_the_valley_of_the_rises():
    floors = np.zeros(1000) + 0.02
    stairs = np.linspace(0.45, 1.2, 400)
    between = np.array([0.12, 0.13, 0.16, 0.17, 0.18, 0.21, 0.22, 0.36, 0.41, 0.42])
    # 0.25-0.30 and 0.30-0.35 hold nothing; the first empty bin wins: its upper edge.
    assert selection.rise_threshold(np.concatenate([floors, stairs, -between])) == 0.3


def test_every_step_of_the_sample_world_gets_a_row(tmp_path):
    out = tmp_path / "out"
    result = run_cli("build", "--split", "val_unseen", "--out", out)
    assert result.exit_code == 0, result.output
    assert "landmark tiers:" in result.output
    entry = json.loads((out / "meta" / "info.json").read_text())["splits"]["val_unseen"]
    assert entry["rows"] == entry["steps"] and entry["dropped_steps"] == {}
    assert sum(entry["tiers"].values()) == entry["rows"]
    assert entry["config"]["landmark_rule"] == "default"
    rows = pq.read_table(out / "data" / "val_unseen-00000-of-00001.parquet").to_pylist()
    tiers = {r["tier"] for r in rows}
    assert tiers <= set(selection.TIERS)
    counted = {t: sum(r["tier"] == t for r in rows) for t in tiers}
    assert counted == entry["tiers"]
    canon = load_canonical()
    for r in rows:
        if r["tier"] == "motion_only":
            assert r["landmark"] == "" and r["positive"] == r["verb"]
            assert r["positive"].split()[-1] not in ("towards", "to", "past", "at", "of", "into")
            assert r["num_negatives"] == 0
        else:
            assert r["positive"].endswith(f" the {r['landmark']}")
        if r["tier"] == "stairs":
            assert r["category"] in ("UP", "DOWN") and "towards" not in r["positive"]
        own = canon.group(r["landmark"])
        assert all(canon.group(n["landmark"]) != own for n in r["negatives"])
        if r["tier"] in ("room", "target", "beside"):
            assert not r["fallback"]
        if r["tier"] in ("room_nondistinctive", "target_nondistinctive", "motion_only"):
            assert r["fallback"]


def test_a_clip_shaped_table_every_view_labelled(tmp_path):
    """CLIP top-5 labels on every view (a synthetic table of CLIP's shape, as benchmarks/bench_build_clip.py):
    no step is motion-only, the labels are canonical ("chairs" -> "chair"), and paper rows are unchanged
    in count (every view has labels: one row per step under both rules)."""
    import random

    from syfis.io.resources import vocab_dir
    from syfis.landmarks import LandmarkTable
    from syfis.sample import default_sample_world

    world = default_sample_world()
    lines = (vocab_dir() / "landmarks.txt").read_text().splitlines()
    vocab = [x for x in lines if x and not x.startswith("#")]
    table = LandmarkTable({"detector": "clip", "model": "synthetic", "k": 5})
    rng = random.Random(0)
    store = world.graphs()
    for scan in store.scans():
        for vp in store[scan].viewpoints:
            for ix in range(NUM_VIEWS):
                labels = rng.sample(vocab, 5)
                table.add((scan, vp, ix), labels, sorted((rng.random() for _ in labels), reverse=True))
    path = tmp_path / "clip.parquet"
    pq.write_table(table.to_arrow(), path)
    for rule in ("default", "paper"):
        out = tmp_path / rule
        result = run_cli("build", "--split", "val_unseen", "--data-dir", world.root, "--landmark-table", path,
                         "--out", out, "--landmark-rule", rule)
        assert result.exit_code == 0, result.output
        entry = json.loads((out / "meta" / "info.json").read_text())["splits"]["val_unseen"]
        assert entry["rows"] == entry["steps"]
    assert entry["tiers"] == {}  # paper: no tiers
    default = json.loads((tmp_path / "default" / "meta" / "info.json").read_text())["splits"]["val_unseen"]
    assert "motion_only" not in default["tiers"] and default["tiers"]["target"] > 0
    rows = pq.read_table(tmp_path / "default" / "data").to_pylist()
    canon = load_canonical()
    assert all(canon.canonical(r["landmark"]) == r["landmark"] for r in rows)


def test_a_table_made_for_the_paper_rule_says_how_to_complete_it(tmp_path):
    from syfis.sample import default_sample_world

    old = tmp_path / "old"
    assert run_cli("build", "--split", "val_unseen", "--out", old, "--landmark-rule", "paper").exit_code == 0
    table = old / "landmarks" / "annotations.parquet"
    result = run_cli("build", "--split", "val_unseen", "--data-dir", default_sample_world().root,
                     "--landmark-table", table, "--out", tmp_path / "new")
    assert result.exit_code == 0, result.output
    text = " ".join(result.output.split())
    assert "made for --landmark-rule paper" in text
    assert f"syfis landmarks --detector annotations --all-views --table {table}" in text
