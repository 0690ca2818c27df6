"""The ``spoken`` move rule and the ``first-clause`` labeller, on hand-worked geometry and sentences."""

from __future__ import annotations

import math

import pytest
from conftest import run_cli
from connectivity_helpers import write_graph

from syfis.errors import SyfisError
from syfis.motion import MotionRule, move_category, path_categories
from syfis.motion.agreement import direction_label
from syfis.world.graph import GraphStore

SCAN = "spokenhouse"


def _add(p: tuple[float, float, float], heading_deg: float, dist: float = 2.0, dz: float = 0.0):
    h = math.radians(heading_deg)
    return (p[0] + dist * math.sin(h), p[1] + dist * math.cos(h), p[2] + dz)


S = (0.0, 0.0, 0.0)
A = _add(S, 14.0)  # snapped into view 12 (heading 0°): round(14 / 30) = 0
POSITIONS = {
    "s": S,
    "a": A,
    "b": _add(A, 40.0),  # 40° from the snapped 0° (RIGHT), 26° from the walked 14° (FORWARD)
    "f": _add(A, -20.0),  # −20° from the snapped 0° (FORWARD), −34° from the walked 14° (LEFT)
    "h": _add(S, 180.0),
    "u": _add(_add(S, 180.0), 180.0, dz=1.5),  # stairs: elevation atan(1.5 / 2) = 36.87°
    "e": _add(S, 90.0),
}
POSITIONS["d"] = _add(POSITIONS["b"], 40.0)
POSITIONS["g"] = _add(POSITIONS["f"], -20.0)
POSITIONS["t"] = _add(POSITIONS["u"], 180.0)
EDGES = [("s", "a"), ("a", "b"), ("b", "d"), ("a", "f"), ("f", "g"), ("s", "h"), ("h", "u"), ("u", "t"),
         ("s", "e")]
START = math.radians(14.0)  # the episode starts facing along s -> a, exactly


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    folder = tmp_path_factory.mktemp("spoken") / "connectivity"
    write_graph(folder, SCAN, POSITIONS, EDGES)
    return GraphStore(folder)[SCAN]


SPOKEN = MotionRule("spoken")
PAPER = MotionRule("paper")


def test_exact_direction_against_the_snapped_view(graph):
    # a -> b is 40° right of view 12's 0° but only 26° right of the 14° the agent walked.
    assert path_categories(graph, list("sabd"), START, PAPER) == ["FORWARD", "RIGHT", "FORWARD", "STOP"]
    assert path_categories(graph, list("sabd"), START, SPOKEN) == ["FORWARD", "FORWARD", "STOP", "STOP"]
    # a -> f is 20° left of 0° (under θh) but 34° left of 14°.
    assert path_categories(graph, list("safg"), START, PAPER) == ["FORWARD", "FORWARD", "FORWARD", "STOP"]
    assert path_categories(graph, list("safg"), START, SPOKEN) == ["FORWARD", "LEFT", "STOP", "STOP"]


def test_the_start_uses_the_exact_heading(graph):
    # Facing 43°: s -> a is 29° left, inside θh; facing 44.5° it is 30.5° left. Both snap to view 13
    # (30°; round(44.5 / 30) = 1), from which the paper rule sees 16° left either way.
    assert path_categories(graph, list("sab"), math.radians(43.0), SPOKEN)[0] == "FORWARD"
    assert path_categories(graph, list("sab"), math.radians(44.5), SPOKEN)[0] == "LEFT"
    assert path_categories(graph, list("sab"), math.radians(44.5), PAPER)[0] == "FORWARD"


def test_stairs_are_named_before_the_first_step_and_the_goal_by_its_end(graph):
    # s -> h is level and leads onto the stairs h -> u; u -> t is level into the goal.
    assert path_categories(graph, list("shut"), math.pi, PAPER) == ["FORWARD", "UP", "FORWARD", "STOP"]
    assert path_categories(graph, list("shut"), math.pi, SPOKEN) == ["UP", "UP", "STOP", "STOP"]
    # A right-angle turn straight into the goal is named by where it ends.
    assert path_categories(graph, list("se"), 0.0, PAPER) == ["RIGHT", "STOP"]
    assert path_categories(graph, list("se"), 0.0, SPOKEN) == ["STOP", "STOP"]


def test_spoken_needs_the_whole_path(graph, tmp_path):
    with pytest.raises(SyfisError, match="categorises whole paths"):
        move_category(graph, "s", "a", 12, SPOKEN)
    result = run_cli("build", "--split", "val_seen", "--motion-rule", "spoken", "--out", tmp_path / "o")
    assert result.exit_code == 1 and "categorises whole paths" in result.output
    assert "Traceback" not in result.output


@pytest.mark.parametrize("sentence, first_word, first_clause", [
    ("turn left at the sofa", "LEFT", "LEFT"),
    ("walk past the couch on the left", "LEFT", None),  # locates the couch
    ("exit the room use the door on your right", "RIGHT", None),
    ("go through the doorway to the left of the stair", "LEFT", None),
    ("walk down the left side of the hall", "LEFT", None),
    ("turn slightly to the left", "LEFT", "LEFT"),  # a turn: the verb comes before "to the left"
    ("turn to your right and wait", "RIGHT", "RIGHT"),
    ("walk past the bar and turn left", "LEFT", None),  # the turn is a later move
    ("walk forward and stop", "FORWARD", "FORWARD"),
    ("and wait by the bed", "STOP", "STOP"),  # a leading "and" opens no second clause
    ("go down the stair and turn left", "DOWN", "DOWN"),
])
def test_labellers(sentence, first_word, first_clause):
    tokens = sentence.split()
    assert direction_label(tokens, "first-word") == first_word
    assert direction_label(tokens, "first-clause") == first_clause
    with pytest.raises(SyfisError, match="unknown labeller"):
        direction_label(tokens, "fancy")
