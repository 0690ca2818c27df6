"""Move categories: which motion indicator describes a move between viewpoints (docs/design.md §3).

Rules:

- ``paper`` (default): UP / DOWN when the move's elevation is at least θe above / below the horizon,
  else RIGHT / LEFT when its heading relative to the agent's view is beyond ±θh, else FORWARD.
- ``reference``: the authors' released scripts, d = pointId(v') − agent view (0–35, no wrap-around):
  4…10 RIGHT, −10…−4 LEFT, ≥ 12 UP, ≤ −12 DOWN, otherwise FORWARD.
- ``goal``: the ``paper`` rule, except that a FORWARD move that arrives at the goal is STOP — people
  name the last move by where it ends ("stop at the bed"), not by its direction.
- ``spoken``: the ``paper`` thresholds on a whole path, read the way people describe it (docs/motion.md):
  the heading is measured against the direction the agent last walked (at the start: the episode's
  exact start heading), not the simulator's 30°-snapped view; a level move that leads onto a
  staircase takes the staircase's UP / DOWN ("go up the stairs" is said before the first step); and a
  level move into the goal is STOP ("… and stop at the bed"). No thresholds beyond θh and θe.
  It needs the neighbouring moves, so it exists only for whole paths (:func:`path_categories`).

The last viewpoint of a path is STOP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from syfis.errors import SyfisError
from syfis.world.geometry import VIEW_STEP, VIEWS_PER_ROW, relative_heading, wrap_angles
from syfis.world.graph import NavGraph, agent_views

CATEGORIES = ("FORWARD", "LEFT", "RIGHT", "UP", "DOWN", "STOP")
RULES = ("paper", "reference", "goal", "spoken")
# Rules that categorise one move on its own (what `syfis build` can use); the others need the whole path.
PER_MOVE_RULES = ("paper", "reference", "goal")
LEVEL = frozenset({"FORWARD", "LEFT", "RIGHT"})

DEFAULT_THETA_H_DEG = 30.0
# Chosen by agreement with FG-R2R val_seen (docs/motion.md, benchmarks/eval_motion_fgr2r.py).
DEFAULT_THETA_E_DEG = 7.5


@dataclass(frozen=True)
class MotionRule:
    """Which rule categorises a move, with its thresholds in degrees."""

    name: str = "paper"
    theta_h_deg: float = DEFAULT_THETA_H_DEG
    theta_e_deg: float = DEFAULT_THETA_E_DEG

    def __post_init__(self) -> None:
        if self.name not in RULES:
            raise SyfisError(f"unknown motion rule {self.name!r}: choose one of {', '.join(RULES)}")
        if not (0.0 <= self.theta_h_deg < 180.0):
            raise SyfisError(f"theta_h must be in [0°, 180°), got {self.theta_h_deg}°")
        if not (0.0 < self.theta_e_deg < 90.0):
            raise SyfisError(f"theta_e must be in (0°, 90°), got {self.theta_e_deg}°")

    def describe(self) -> str:
        if self.name == "reference":
            return "reference (pointId difference 4…10 / ≥12, no wrap-around)"
        return f"{self.name} (θh={self.theta_h_deg:g}°, θe={self.theta_e_deg:g}°)"


def _paper_tests(rel_heading, elevation, rule: MotionRule) -> list:
    """The ``paper`` rule's tests, first match wins, else FORWARD: on floats or numpy arrays alike."""
    theta_e, theta_h = math.radians(rule.theta_e_deg), math.radians(rule.theta_h_deg)
    return [("UP", elevation >= theta_e), ("DOWN", elevation <= -theta_e),
            ("RIGHT", rel_heading > theta_h), ("LEFT", rel_heading < -theta_h)]


def _reference_tests(d) -> list:
    """The ``reference`` rule's tests on d = pointId − agent view (ints or numpy arrays alike)."""
    return [("UP", d >= 12), ("DOWN", d <= -12),
            ("RIGHT", (d >= 4) & (d <= 10)), ("LEFT", (d >= -10) & (d <= -4))]


def _first(tests: list) -> str:
    return next((name for name, hit in tests if hit), "FORWARD")


def category_from_angles(rel_heading: float, elevation: float, rule: MotionRule) -> str:
    """The ``paper`` thresholds applied to a relative heading and an elevation (radians)."""
    return _first(_paper_tests(rel_heading, elevation, rule))


def category_from_view_difference(target_point_id: int, agent_view: int) -> str:
    """The ``reference`` rule: plain difference of view indices, without wrap-around."""
    return _first(_reference_tests(target_point_id - agent_view))


def _require_per_move(rule: MotionRule) -> None:
    if rule.name not in PER_MOVE_RULES:
        raise SyfisError(f"rule {rule.name!r} categorises whole paths (it looks at the previous and the next "
                         f"move); per-move rules, as `syfis build` needs: {', '.join(PER_MOVE_RULES)}")


def move_category_ids(heading: np.ndarray, elevation: np.ndarray, point_id: np.ndarray,
                      agent_view: np.ndarray, arrives_at_goal: np.ndarray,
                      rule: MotionRule = MotionRule()) -> np.ndarray:
    """:func:`move_category` of many moves at once, as indices into :data:`CATEGORIES`.

    Per move: the candidate's ``heading``, ``elevation`` (radians) and ``point_id``, the agent's view
    and whether the move ends the path. The same comparisons on the same float64 values as the
    per-move function, so the categories are identical (``tests/test_motion_rules.py``).
    """
    _require_per_move(rule)
    ids = {name: i for i, name in enumerate(CATEGORIES)}
    agent_view = np.asarray(agent_view, dtype=np.int64)
    if rule.name == "reference":
        tests = _reference_tests(np.asarray(point_id, dtype=np.int64) - agent_view)
    else:
        rel = wrap_angles(np.asarray(heading, dtype=np.float64) - VIEW_STEP * (agent_view % VIEWS_PER_ROW))
        tests = _paper_tests(rel, np.asarray(elevation, dtype=np.float64), rule)
    out = np.select([hit for _, hit in tests], [ids[name] for name, _ in tests], ids["FORWARD"])
    if rule.name == "goal":
        out = np.where(np.asarray(arrives_at_goal, dtype=bool) & (out == ids["FORWARD"]), ids["STOP"], out)
    return out


def move_category(graph: NavGraph, viewpoint: str, next_viewpoint: str, agent_view: int,
                  rule: MotionRule = MotionRule(), arrives_at_goal: bool = False) -> str:
    """Category of the move ``viewpoint -> next_viewpoint`` for an agent looking along ``agent_view``.

    ``arrives_at_goal`` (``next_viewpoint`` ends the path) matters only to the ``goal`` rule.
    """
    _require_per_move(rule)
    cand = graph.candidate(viewpoint, next_viewpoint)
    if rule.name == "reference":
        return category_from_view_difference(cand.point_id, agent_view)
    category = category_from_angles(cand.rel_heading(agent_view), cand.elevation, rule)
    if rule.name == "goal" and arrives_at_goal and category == "FORWARD":
        return "STOP"
    return category


def path_categories(graph: NavGraph, path: list[str], start_heading: float,
                    rule: MotionRule = MotionRule()) -> list[str]:
    """One category per viewpoint of ``path``: the move leaving it, and STOP at the last one."""
    if not path:
        return []
    if rule.name == "spoken":
        return _spoken_categories(graph, path, start_heading, rule)
    views = agent_views(graph, path, start_heading)
    last = len(path) - 1
    out = [move_category(graph, a, b, views[i], rule, arrives_at_goal=i + 1 == last)
           for i, (a, b) in enumerate(zip(path, path[1:], strict=False))]
    out.append("STOP")
    return out


def _spoken_categories(graph: NavGraph, path: list[str], start_heading: float, rule: MotionRule) -> list[str]:
    """The ``spoken`` rule (see the module docstring); one category per viewpoint, STOP at the last."""
    out = []
    facing = start_heading  # the direction the agent last walked, exact (radians)
    for a, b in zip(path, path[1:], strict=False):
        cand = graph.candidate(a, b)
        out.append(category_from_angles(relative_heading(cand.heading, facing), cand.elevation, rule))
        facing = cand.heading
    # A level move that leads onto stairs is named by the stairs: "go up the stairs" starts before them.
    for i in range(len(out) - 1):
        if out[i] in LEVEL and out[i + 1] in ("UP", "DOWN"):
            out[i] = out[i + 1]
    if out and out[-1] in LEVEL:
        out[-1] = "STOP"  # the move into the goal is named by where it ends
    out.append("STOP")
    return out
