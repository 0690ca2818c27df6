"""Landmark sets per step (docs/design.md §5) on hand-made views, and their keyed computation on a graph."""

from __future__ import annotations

import numpy as np
import pytest

from syfis.builder import sets
from syfis.builder.keyed import keyed_sets, views_of_keys
from syfis.builder.world import GraphIndex
from syfis.geometry import NUM_VIEWS
from syfis.graph import NavGraph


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
