"""Matterport3D simulator geometry, recomputed exactly from the navigation graphs.

Conventions (docs/design.md §2): z is up; heading = atan2(dx, dy), 0 along +y, clockwise positive;
elevation = atan2(dz, hypot(dx, dy)). All angles are radians unless a name ends in ``_deg``.
"""

from __future__ import annotations

import math

import numpy as np

NUM_VIEWS = 36
VIEWS_PER_ROW = 12
VIEW_STEP = math.radians(30.0)
IMAGE_WIDTH = 640
IMAGE_HEIGHT = 480
VFOV = math.radians(60.0)
# The simulator's visibility test uses VFOV * width / height / 2 (40°), not the true half-HFOV (37.6°).
VISIBLE_HALF_WIDTH = VFOV * IMAGE_WIDTH / IMAGE_HEIGHT / 2.0

_TWO_PI = 2.0 * math.pi


def wrap_angle(angle: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    wrapped = math.fmod(angle, _TWO_PI)
    if wrapped <= -math.pi:
        wrapped += _TWO_PI
    elif wrapped > math.pi:
        wrapped -= _TWO_PI
    return wrapped


def wrap_angles(angles: np.ndarray) -> np.ndarray:
    """:func:`wrap_angle` of every element: the same IEEE operations, so the same values."""
    wrapped = np.fmod(np.asarray(angles, dtype=np.float64), _TWO_PI)
    wrapped = np.where(wrapped <= -math.pi, wrapped + _TWO_PI, wrapped)
    return np.where(wrapped > math.pi, wrapped - _TWO_PI, wrapped)


def normalize_heading(angle: float) -> float:
    """Wrap a heading to [0, 2*pi)."""
    wrapped = math.fmod(angle, _TWO_PI)
    if wrapped < 0:
        wrapped += _TWO_PI
    # fmod of a tiny negative number can round up to exactly 2*pi
    return 0.0 if wrapped >= _TWO_PI else wrapped


def heading_of(dx: float, dy: float) -> float:
    """Heading of a horizontal direction: 0 along +y, clockwise positive, in (-pi, pi]."""
    return math.atan2(dx, dy)


def elevation_of(dx: float, dy: float, dz: float) -> float:
    """Elevation of a direction above the horizontal plane."""
    return math.atan2(dz, math.hypot(dx, dy))


def view_heading(ix: int) -> float:
    """Heading of discretized view ``ix`` (0-35), in [0, 2*pi)."""
    return VIEW_STEP * (ix % VIEWS_PER_ROW)


def view_elevation(ix: int) -> float:
    """Elevation of view ``ix``: rows 0-11 look down (-30°), 12-23 level, 24-35 up (+30°)."""
    return VIEW_STEP * (ix // VIEWS_PER_ROW - 1)


def view_index(heading_ix: int, elevation_row: int) -> int:
    """View index from a heading column (0-11, wrapped) and an elevation row (0 down, 1 level, 2 up)."""
    return elevation_row * VIEWS_PER_ROW + heading_ix % VIEWS_PER_ROW


def start_view_index(heading: float) -> int:
    """Agent's view index at the start of an episode: the nearest 30° heading, level row.

    The simulator normalises the heading to [0, 2*pi) and snaps it with C++ ``std::lround`` (round,
    not floor; exact halves such as 15° go up, away from zero), then wraps column 12 to 0.
    """
    column = math.floor(normalize_heading(heading) / VIEW_STEP + 0.5) % VIEWS_PER_ROW
    return view_index(column, 1)


_VIEWS = np.arange(NUM_VIEWS)
_VIEW_HEADINGS = VIEW_STEP * (_VIEWS % VIEWS_PER_ROW)  # view_heading of every view, as floats
_VIEW_ELEVATIONS = VIEW_STEP * (_VIEWS // VIEWS_PER_ROW - 1)


def _view_offsets(headings: np.ndarray) -> np.ndarray:
    """``wrap_angle(heading − view_heading(ix))`` for every heading (rows) and view (columns).

    The same IEEE operations as :func:`wrap_angle` (fmod, then one ±2π), so the values are equal.
    """
    wrapped = np.fmod(np.asarray(headings, dtype=np.float64)[:, None] - _VIEW_HEADINGS[None, :], _TWO_PI)
    wrapped = np.where(wrapped > math.pi, wrapped - _TWO_PI, wrapped)
    return np.where(wrapped <= -math.pi, wrapped + _TWO_PI, wrapped)


def visible_views(heading: float) -> list[int]:
    """The views (ascending) in which the simulator lists a navigable location at ``heading``.

    The simulator's test is ``cos(Δh) >= cos(VFOV * width / height / 2)``: |Δh| ≤ 40°, whatever the
    elevation, so a location shows up in 2 or 3 heading columns of every elevation row.
    """
    return np.flatnonzero(np.abs(_view_offsets(np.array([heading]))[0]) <= VISIBLE_HALF_WIDTH).tolist()


def point_ids(headings: np.ndarray, elevations: np.ndarray) -> np.ndarray:
    """:func:`point_id` of many locations at once (a graph's edges), one numpy pass."""
    dh = _view_offsets(headings)
    de = np.asarray(elevations, dtype=np.float64)[:, None] - _VIEW_ELEVATIONS[None, :]
    dist = np.where(np.abs(dh) <= VISIBLE_HALF_WIDTH, np.sqrt(dh * dh + de * de), np.inf)
    best = np.argmin(dist, axis=1)  # the first minimum: ties go to the lower view index
    # Every heading is within 15° of some view column, so a view always qualifies.
    return np.where(np.isfinite(dist[np.arange(len(best)), best]), best, -1) if len(best) else best


def point_id(heading: float, elevation: float) -> int:
    """The discretized view in which the simulator places a navigable location.

    Among the :func:`visible_views` of the location, the one minimising sqrt(Δh² + Δe²) (Δh wrapped,
    Δe = elevation − view elevation); ties go to the lower view index, as a scan over views 0-35 that
    keeps the first minimum does.
    """
    return int(point_ids(np.array([heading]), np.array([elevation]))[0])


def relative_heading(heading: float, agent_heading: float) -> float:
    """Heading of a direction relative to the agent's heading, wrapped to (-pi, pi]."""
    return wrap_angle(heading - agent_heading)


def angle_feature(rel_heading: float, elevation: float, repeat: int = 32) -> np.ndarray:
    """The VLN angle feature ``[sin h, cos h, sin e, cos e] × repeat`` as float32."""
    base = np.array(
        [math.sin(rel_heading), math.cos(rel_heading), math.sin(elevation), math.cos(elevation)],
        dtype=np.float32,
    )
    return np.tile(base, repeat)
