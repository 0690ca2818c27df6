"""Move categories (docs/design.md §3) on a hand-made house whose geometry is worked out by hand."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from syfis.errors import SyfisError
from syfis.motion import MotionRule, move_category, path_categories
from syfis.world.graph import GraphStore, agent_views

SCAN = "toyhouse"


def _pose(x: float, y: float, z: float) -> list[float]:
    return [1.0, 0.0, 0.0, x, 0.0, 1.0, 0.0, y, 0.0, 0.0, 1.0, z, 0.0, 0.0, 0.0, 1.0]


def _polar(heading_deg: float, dist: float = 2.0, dz: float = 0.0) -> tuple[float, float, float]:
    h = math.radians(heading_deg)
    return (dist * math.sin(h), dist * math.cos(h), dz)


# Around the hub "c" at the origin (heading 0 = +y, clockwise positive):
POSITIONS = {
    "c": (0.0, 0.0, 0.0),
    "n": _polar(0.0),                  # straight ahead of an agent facing 0°
    "e": _polar(90.0),                 # a right angle to the right
    "e2": (4.0, 0.0, 0.0),             # further east of "e"
    "w": _polar(-90.0),                # a right angle to the left
    "ne": _polar(20.0),                # 20° right of north: across 0°/360° for an agent facing 330°
    "up": (0.0, 2.0, 1.5),             # stairs up: elevation atan(1.5 / 2) = 36.87°
    "down": (0.0, -2.0, -1.2),         # stairs down behind: heading 180°, elevation -30.96°
    "ramp": (0.0, 2.0, 0.25),          # a gentle ramp: elevation atan(0.25 / 2) = 7.13°
}
EDGES = [("c", v) for v in ("n", "e", "w", "ne", "up", "down", "ramp")] + [("e", "e2")]


def write_house(connectivity_dir: Path) -> GraphStore:
    """Write the toy house as ``<scan>_connectivity.json`` in the real format."""
    ids = list(POSITIONS)
    linked = {(a, b) for a, b in EDGES} | {(b, a) for a, b in EDGES}
    records = [{"image_id": vp, "pose": _pose(*POSITIONS[vp]), "included": True, "height": 1.5,
                "visible": [(vp, o) in linked for o in ids], "unobstructed": [(vp, o) in linked for o in ids]}
               for vp in ids]
    connectivity_dir.mkdir(parents=True, exist_ok=True)
    (connectivity_dir / f"{SCAN}_connectivity.json").write_text(json.dumps(records))
    return GraphStore(connectivity_dir)


@pytest.fixture
def graph(tmp_path):
    return write_house(tmp_path / "connectivity")[SCAN]


PAPER = MotionRule("paper", 30.0, 7.5)
REFERENCE = MotionRule("reference")


def deg(d: float) -> float:
    return math.radians(d)


def test_point_ids_of_the_toy_house(graph):
    # The reference rule depends on these; they follow from docs/design.md §2 by hand.
    pid = {c.viewpoint: c.point_id for c in graph.candidates("c")}
    assert pid["n"] == 12 and pid["e"] == 15 and pid["w"] == 21 and pid["ne"] == 13
    assert pid["up"] == 24 and pid["down"] == 6 and pid["ramp"] == 12


def test_paper_rule_turns_and_straight(graph):
    facing_north = 12
    assert move_category(graph, "c", "n", facing_north, PAPER) == "FORWARD"
    assert move_category(graph, "c", "e", facing_north, PAPER) == "RIGHT"
    assert move_category(graph, "c", "w", facing_north, PAPER) == "LEFT"
    assert move_category(graph, "c", "ne", facing_north, PAPER) == "FORWARD"  # 20° < θh
    assert move_category(graph, "c", "ne", facing_north, MotionRule("paper", 15.0, 7.5)) == "RIGHT"


def test_headings_across_zero(graph):
    facing_330 = 23  # heading 330°: "ne" at 20° is 50° to the right, not 310° to the left
    assert move_category(graph, "c", "ne", facing_330, PAPER) == "RIGHT"
    # The reference rule takes 13 − 23 = −10 without wrap-around: LEFT.
    assert move_category(graph, "c", "ne", facing_330, REFERENCE) == "LEFT"
    facing_0 = 12  # "w" at 270° is 90° left, never 270° right
    assert move_category(graph, "c", "w", facing_0, PAPER) == "LEFT"
    assert move_category(graph, "c", "w", facing_0, REFERENCE) == "RIGHT"  # 21 − 12 = 9
    assert move_category(graph, "c", "e", facing_0, REFERENCE) == "FORWARD"  # 15 − 12 = 3


def test_start_heading_just_below_360_snaps_to_north(graph):
    # 350° rounds to the 0° view (12): "ne" at 20° is straight on.
    assert path_categories(graph, ["c", "ne"], deg(350.0), PAPER) == ["FORWARD", "STOP"]
    assert path_categories(graph, ["c", "ne"], deg(330.0), PAPER) == ["RIGHT", "STOP"]


def test_stairs(graph):
    assert move_category(graph, "c", "up", 12, PAPER) == "UP"
    assert move_category(graph, "c", "down", 12, PAPER) == "DOWN"  # behind the agent, but downstairs
    assert move_category(graph, "c", "up", 12, REFERENCE) == "UP"  # 24 − 12 = 12
    assert move_category(graph, "c", "down", 12, REFERENCE) == "LEFT"  # 6 − 12 = −6
    # θe decides whether a 7.13° ramp is a staircase.
    assert move_category(graph, "c", "ramp", 12, MotionRule("paper", 30.0, 7.5)) == "FORWARD"
    assert move_category(graph, "c", "ramp", 12, MotionRule("paper", 30.0, 5.0)) == "UP"
    assert move_category(graph, "c", "up", 12, MotionRule("paper", 30.0, 40.0)) == "FORWARD"


def test_path_categories_follow_the_agent_view_and_end_with_stop(graph):
    path = ["c", "e", "e2"]
    # After turning right into "e" the agent faces 90° (pointId 15), so "e" -> "e2" is straight on.
    assert agent_views(graph, path, 0.0) == [12, 15, 15]
    assert path_categories(graph, path, 0.0, PAPER) == ["RIGHT", "FORWARD", "STOP"]
    assert path_categories(graph, path, 0.0, REFERENCE) == ["FORWARD", "FORWARD", "STOP"]
    assert path_categories(graph, ["c"], 0.0, PAPER) == ["STOP"]
    assert path_categories(graph, [], 0.0, PAPER) == []


def test_goal_rule_names_a_straight_arrival_stop(graph):
    goal = MotionRule("goal", 30.0, 7.5)
    assert path_categories(graph, ["c", "n"], 0.0, goal) == ["STOP", "STOP"]
    assert path_categories(graph, ["c", "e"], 0.0, goal) == ["RIGHT", "STOP"]  # a turn keeps its name
    assert path_categories(graph, ["c", "e", "e2"], 0.0, goal) == ["RIGHT", "STOP", "STOP"]
    assert path_categories(graph, ["c", "e", "e2"], 0.0, PAPER) == ["RIGHT", "FORWARD", "STOP"]


def test_default_rule_and_bad_rules():
    rule = MotionRule()
    assert (rule.name, rule.theta_h_deg, rule.theta_e_deg) == ("paper", 30.0, 7.5)
    with pytest.raises(SyfisError, match="unknown motion rule"):
        MotionRule("papr")
    with pytest.raises(SyfisError, match="theta_e"):
        MotionRule("paper", 30.0, 0.0)
    with pytest.raises(dataclasses_frozen_error()):
        rule.name = "reference"  # type: ignore[misc]


def dataclasses_frozen_error():
    import dataclasses

    return dataclasses.FrozenInstanceError


def test_many_moves_at_once_agree_with_one_move_at_a_time(graph):
    """The build categorises every distinct (edge, agent view, arrival) in one numpy pass: it must give what
    the per-move rule gives — for every move of the toy house (its hand-checked cases above included),
    every agent view and both arrivals, at thresholds that put edges on each side."""
    import numpy as np

    from syfis.motion.rules import CATEGORIES, move_category_ids

    moves = [(vp, c) for vp in graph.viewpoints for c in graph.candidates(vp)]
    cases = [(vp, c, view, arrives) for vp, c in moves for view in range(36) for arrives in (False, True)]
    for rule in (PAPER, REFERENCE, MotionRule("goal", 30.0, 7.5), MotionRule("paper", 15.0, 5.0),
                 MotionRule("paper", 0.0, 40.0)):
        got = move_category_ids(np.array([c.heading for _, c, _, _ in cases]),
                                np.array([c.elevation for _, c, _, _ in cases]),
                                np.array([c.point_id for _, c, _, _ in cases]),
                                np.array([view for _, _, view, _ in cases]),
                                np.array([arrives for *_, arrives in cases]), rule)
        want = [move_category(graph, vp, c.viewpoint, view, rule, arrives_at_goal=arrives)
                for vp, c, view, arrives in cases]
        assert [CATEGORIES[i] for i in got] == want
        assert len(set(want)) >= 3
    with pytest.raises(SyfisError, match="whole paths"):
        move_category_ids(*[np.zeros(1)] * 5, MotionRule("spoken"))
