"""Landmark sets per step (docs/design.md §5) on hand-made views, and their keyed computation on a graph."""

from __future__ import annotations

import numpy as np
import pytest

from syfis.builder import sets
from syfis.builder.keyed import keyed_sets, views_of_keys
from syfis.builder.world import GraphIndex
from syfis.world.geometry import NUM_VIEWS
from syfis.world.graph import NavGraph


def test_paper_sets_in_rank_order():
    s = sets.landmark_sets(
        ["kitchen", "room", "table", "door"],
        [0.5, 0.3, 0.15, 0.05],
        [["room", "bed frame"], ["door", "lamp"]],
    )
    assert s.distinctive == ("kitchen", "table")  # T ∖ O, T's rank order
    assert s.hard == ("room", "door")  # T ∩ O, T's rank order
    assert s.easy == ("bed frame", "lamp")  # O ∖ T, sorted
    assert s.target_scores == (0.5, 0.3, 0.15, 0.05)
    pos = sets.choose_positive(s, "top1")
    assert pos.landmark == "kitchen" and not pos.fallback and pos.hard_pool == ("room", "door")


def test_duplicate_labels_in_a_view_count_once_with_their_best_score():
    s = sets.landmark_sets(["chair", "chair", "rug"], [0.4, 0.2, 0.1], [])
    assert s.target == ("chair", "rug") and s.target_scores == (0.4, 0.1)


def test_candidates_in_the_targets_own_view_are_left_out_of_O():
    labels = {12: (("sofa", "lamp"), (0.6, 0.2)), 15: (("lamp",), (0.9,)), 18: (("sink",), (0.5,))}
    # Candidates in views 12 (the target), 12 (another one in the same image), 15 and 18.
    found, pos = sets.step_positive(labels.get, [12, 15, 12, 18], 12, "top1")
    assert sets.other_views([12, 15, 12, 18], 12) == [15, 18]
    assert found.distinctive == ("sofa",) and found.hard == ("lamp",) and found.easy == ("sink",)
    assert pos.landmark == "sofa"


def test_empty_distinctive_top1_falls_back_and_skip_skips():
    s = sets.landmark_sets(["room", "door"], [0.7, 0.3], [["door"], ["room", "rug"]])
    assert s.distinctive == ()
    top1 = sets.choose_positive(s, "top1")
    assert (top1.landmark, top1.fallback, top1.reason) == ("room", True, None)
    assert top1.hard_pool == ("door",)  # the fallback landmark cannot be its own negative
    assert top1.easy_pool == ("rug",)
    skip = sets.choose_positive(s, "skip")
    assert (skip.landmark, skip.reason) == (None, sets.REASON_NO_DISTINCTIVE)
    with pytest.raises(ValueError):
        sets.choose_positive(s, "random")


def test_empty_target_view_and_undetected_views_are_named_reasons():
    assert (
        sets.choose_positive(sets.landmark_sets([], [], [["door"]]), "top1").reason
        == sets.REASON_NO_LANDMARKS
    )
    _, pos = sets.step_positive({15: (("lamp",), (1.0,))}.get, [12, 15], 12, "top1")
    assert pos.reason == sets.REASON_VIEW_NOT_DETECTED
    _, pos = sets.step_positive({12: (("lamp",), (1.0,))}.get, [12, 15], 12, "top1")
    assert pos.reason == sets.REASON_CANDIDATE_NOT_DETECTED


def _star_graph() -> NavGraph:
    """A at the origin; B north (view 12), C east (view 15), D south (view 18), E north-ish (view 12)."""
    ids = ["A", "B", "C", "D", "E"]
    pos = np.array([[0, 0, 1.5], [0, 2, 1.5], [2, 0, 1.5], [0, -2, 1.5], [0.2, 3, 1.5]], dtype=float)
    nbs = {"A": ["B", "C", "D", "E"], "B": ["A"], "C": ["A"], "D": ["A"], "E": ["A"]}
    return NavGraph("scanX", ids, pos, nbs)


def test_keyed_sets_for_a_move_and_for_stop():
    graph = _star_graph()
    assert [c.point_id for c in graph.candidates("A")] == [12, 15, 18, 12]
    index = GraphIndex({"scanX": graph})
    table = {
        ("scanX", "A", 12): (("sofa", "lamp"), (0.6, 0.2)),
        ("scanX", "A", 15): (("lamp", "tv"), (0.9, 0.1)),
        ("scanX", "A", 18): (("sink",), (0.5,)),
    }
    a = index.scan_offset["scanX"] + graph.index["A"]
    move_key = a * NUM_VIEWS + 12  # A -> B: target view 12
    stop_key = a * NUM_VIEWS + 15  # STOP at A looking along view 15: T = labels(15), C = all candidates
    keyed = keyed_sets(np.array([stop_key, move_key, move_key]), index, lambda *v: table.get(v), "top1")
    assert keyed.keys.tolist() == [move_key, stop_key]
    d, h, e = (keyed.columns[c].to_pylist() for c in ("distinctive", "hard", "easy"))
    assert (d[0], h[0], e[0]) == (["sofa"], ["lamp"], ["sink", "tv"])
    assert (d[1], h[1], e[1]) == (["tv"], ["lamp"], ["sink", "sofa"])
    assert [keyed.labels[i] for i in keyed.positive] == ["sofa", "tv"]
    assert keyed.reason == ["", ""]
    assert views_of_keys(np.array([move_key]), index) == [
        ("scanX", "A", 12),
        ("scanX", "A", 15),
        ("scanX", "A", 18),
    ]


def _random_world(rng: np.random.Generator, viewpoints: int = 12) -> NavGraph:
    """Viewpoints at random places, each joined to a few random others (both ways)."""
    ids = [f"v{i}" for i in range(viewpoints)]
    pos = np.c_[rng.uniform(-4, 4, (viewpoints, 2)), np.full(viewpoints, 1.5)]
    nbs: dict[str, set[str]] = {i: set() for i in ids}
    for a in range(viewpoints):
        for b in rng.choice(viewpoints, size=3, replace=False).tolist():
            if a != b:
                nbs[ids[a]].add(ids[b])
                nbs[ids[b]].add(ids[a])
    return NavGraph("scanR", ids, pos, {k: sorted(v) for k, v in nbs.items()})


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("policy", sets.NO_DISTINCTIVE_POLICIES)
def test_keyed_sets_equal_step_positive_key_by_key(seed, policy):
    """The vectorised sets against the per-step definition, on random labels from a small vocabulary
    (overlaps, repeated labels in a view, empty views, views never detected)."""
    import hashlib

    rng = np.random.default_rng(seed)
    graph = _random_world(rng)
    index = GraphIndex({"scanR": graph})
    vocab = ["bed", "chair", "door", "lamp", "rug", "sofa", "tv"]
    table: dict[tuple, tuple | None] = {}
    for vp in graph.ids:
        for ix in range(NUM_VIEWS):
            if rng.random() < 0.04:
                continue  # never detected
            labels = tuple(rng.choice(vocab, size=int(rng.integers(0, 5))).tolist())
            table[("scanR", vp, ix)] = (labels, tuple(rng.random(len(labels)).round(3).tolist()))
    keys = rng.integers(0, len(graph.ids) * NUM_VIEWS, size=60)
    keyed = keyed_sets(keys, index, lambda *v: table.get(v), policy)

    lookups = hashlib.sha256()
    labels: dict[str, None] = {}
    expected: dict[str, list] = {c: [] for c in ("reason", "positive", "fallback", "hard", "easy", "cols")}
    for key in np.unique(keys).tolist():
        g, t = divmod(key, NUM_VIEWS)
        vp = index.vp_names[g]

        def view_labels(ix: int, vp: str = vp) -> tuple | None:
            lookups.update(repr(("scanR", vp, ix, table.get(("scanR", vp, ix)))).encode())
            return table.get(("scanR", vp, ix))

        found, pos = sets.step_positive(view_labels, index.candidate_views(g), t, policy)
        expected["reason"].append(pos.reason or "")
        expected["positive"].append(pos.landmark)
        expected["fallback"].append(pos.fallback)
        expected["hard"].append(list(pos.hard_pool))
        expected["easy"].append(list(pos.easy_pool))
        expected["cols"].append(None if found is None else (
            list(found.target), list(found.target_scores), list(found.distinctive), list(found.hard),
            list(found.easy)))
        if pos.landmark is not None:
            labels.update(dict.fromkeys([pos.landmark, *pos.hard_pool, *pos.easy_pool]))

    assert keyed.reason == expected["reason"]
    assert keyed.labels == list(labels)  # ids in first-use order
    assert [keyed.labels[i] if i >= 0 else None for i in keyed.positive] == expected["positive"]
    assert keyed.fallback.tolist() == expected["fallback"]
    pool = {name: [[keyed.labels[i] for i in flat[s:s + n]] for s, n in zip(start, size, strict=True)]
            for name, flat, start, size in (("hard", keyed.hard_flat, keyed.hard_start, keyed.hard_size),
                                            ("easy", keyed.easy_flat, keyed.easy_start, keyed.easy_size))}
    assert pool["hard"] == expected["hard"] and pool["easy"] == expected["easy"]
    columns = [keyed.columns[c].to_pylist() for c in ("target_labels", "target_scores", "distinctive", "hard",
                                                      "easy")]
    got = [None if row[0] is None else list(row) for row in zip(*columns, strict=True)]
    want = [None if row is None else [row[0], [np.float32(s).item() for s in row[1]], *row[2:]]
            for row in expected["cols"]]
    assert got == want
    assert keyed.digest == lookups.hexdigest()
    assert set(keyed.reason) > {""}  # the random world does reach named reasons


def test_keyed_sets_of_no_keys_and_of_views_without_labels():
    graph = _star_graph()
    index = GraphIndex({"scanX": graph})
    none = keyed_sets(np.array([], dtype=np.int64), index, lambda *v: None, "top1")
    assert (none.keys.tolist(), none.reason, none.labels, len(none.columns["easy"])) == ([], [], [], 0)
    a = index.scan_offset["scanX"] + graph.index["A"]
    empty = keyed_sets(np.array([a * NUM_VIEWS + 12]), index, lambda *v: ((), ()), "top1")
    assert empty.reason == [sets.REASON_NO_LANDMARKS] and empty.positive.tolist() == [-1]
    assert empty.columns["target_labels"].to_pylist() == [[]] and empty.columns["easy"].to_pylist() == [[]]
