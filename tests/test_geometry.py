"""Simulator geometry (docs/design.md §2) against values computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from syfis.world import geometry as g

deg = math.radians


def column_of(ix: int) -> int:
    return ix % 12


def test_thirty_six_views_headings_and_rows():
    # 0-11 look down, 12-23 level, 24-35 up; heading 30° per column.
    assert [round(math.degrees(g.view_heading(ix))) for ix in (0, 1, 11, 12, 17, 23, 24, 35)] == \
        [0, 30, 330, 0, 150, 330, 0, 330]
    assert [round(math.degrees(g.view_elevation(ix))) for ix in (0, 11, 12, 23, 24, 35)] == \
        [-30, -30, 0, 0, 30, 30]
    assert g.view_index(0, 1) == 12
    assert g.view_index(12, 1) == 12  # column wraps
    assert g.view_index(-1, 2) == 35
    assert g.view_index(5, 0) == 5


@pytest.mark.parametrize(("dx", "dy", "dz", "heading_deg", "elevation_deg"), [
    (0, 1, 0, 0, 0),          # +y is heading 0
    (1, 0, 0, 90, 0),         # clockwise positive: +x is 90°
    (-1, 0, 0, -90, 0),
    (0, -1, 0, 180, 0),       # atan2(0, -1) = +pi
    (1, 1, 0, 45, 0),
    (0, 2, 2, 0, 45),         # up a staircase
    (0, 3, -math.sqrt(3), 0, -30),
    (3, 4, 5, math.degrees(math.atan2(3, 4)), 45),
])
def test_heading_and_elevation_of_a_move(dx, dy, dz, heading_deg, elevation_deg):
    assert math.degrees(g.heading_of(dx, dy)) == pytest.approx(heading_deg)
    assert math.degrees(g.elevation_of(dx, dy, dz)) == pytest.approx(elevation_deg)


def test_wrap_and_normalize():
    assert g.wrap_angle(math.pi) == pytest.approx(math.pi)
    assert g.wrap_angle(-math.pi) == pytest.approx(math.pi)  # (-pi, pi]: -pi maps to +pi
    assert g.wrap_angle(3 * math.pi) == pytest.approx(math.pi)
    assert g.wrap_angle(deg(350)) == pytest.approx(deg(-10))
    assert g.wrap_angle(deg(-190)) == pytest.approx(deg(170))
    assert g.normalize_heading(deg(-10)) == pytest.approx(deg(350))
    assert g.normalize_heading(deg(720)) == pytest.approx(0.0)
    assert 0.0 <= g.normalize_heading(-1e-18) < 2 * math.pi  # never exactly 2*pi


@pytest.mark.parametrize(("heading_deg", "ix"), [
    (0, 12),
    (14, 12),
    (15, 13),     # exact half goes up, like the simulator's std::lround
    (44, 13),     # 1.47 columns -> 1 (floor would also give 1)
    (46, 14),     # 1.53 -> 2 (floor would give 1)
    (350, 12),    # 11.67 -> 12 -> wraps to column 0 (floor would give 11 -> view 23)
    (345, 12),    # 11.5 -> 12 -> column 0
    (344, 23),
    (-10, 12),    # negative headings are normalised first
    (180, 18),
    (400, 13),    # 40° after normalisation
])
def test_start_view_index_rounds_to_the_nearest_column(heading_deg, ix):
    assert g.start_view_index(deg(heading_deg)) == ix


def test_visible_views_forty_degree_window():
    # A location at heading 0° is inside the ±40° window of columns 330°, 0°, 30° in every row.
    assert g.visible_views(0.0) == [0, 1, 11, 12, 13, 23, 24, 25, 35]
    # At 45°: columns 30° and 60° are 15° away; 0° and 90° are 45° away, outside 40°.
    assert g.visible_views(deg(45)) == [1, 2, 13, 14, 25, 26]
    # At 5°: 0° (5°), 30° (25°), 330° (35°) are inside; 60° (55°) is not.
    assert g.visible_views(deg(5)) == [0, 1, 11, 12, 13, 23, 24, 25, 35]
    # At 38°: 0° is 38° away (inside, because the window is 40° not the true half-HFOV 37.6°).
    assert [column_of(ix) for ix in g.visible_views(deg(38))][:3] == [0, 1, 2]
    assert pytest.approx(deg(40)) == g.VISIBLE_HALF_WIDTH


@pytest.mark.parametrize(("heading_deg", "elevation_deg", "ix"), [
    (0, 0, 12),
    (90, 0, 15),
    (-90, 0, 21),
    (180, 0, 18),
    (355, 0, 12),    # 5° from column 0, 25° from column 11: wraps to column 0
    (-5, 0, 12),
    (340, 0, 23),    # 20° from 0°, 10° from 330°
    (44, 0, 13),
    (46, 0, 14),
    (0, 45, 24),     # up a staircase: up row
    (0, -45, 0),     # down a staircase: down row
    (0, 14, 12),     # 14° above horizontal is still nearer the level row
    (0, 16, 24),
    (100, -20, 3),   # column 90° (Δh 10°) and down row (Δe 10°)
    (15, 0, 12),     # tie between 0° and 30°: lower index
    (0, 15, 12),     # tie between level and up rows: lower index
    (15, 15, 12),    # four-way tie (views 12, 13, 24, 25): lowest index
    (15, -15, 0),    # tie between rows 0 and 1 and columns 0 and 1: view 0
])
def test_point_id(heading_deg, elevation_deg, ix):
    assert g.point_id(deg(heading_deg), deg(elevation_deg)) == ix


def test_point_id_is_the_nearest_view_of_a_sweep():
    # The pointId view is the nearest column (at most 15° away in heading) in the nearest row.
    for h in np.arange(-180.0, 360.0, 7.3):
        for e in (-50.0, -20.0, -3.0, 0.0, 8.0, 22.0, 60.0):
            ix = g.point_id(deg(h), deg(e))
            dh = math.degrees(abs(g.wrap_angle(deg(h) - g.view_heading(ix))))
            assert dh <= 15.0 + 1e-9
            expected_row = 0 if e < -15 else (2 if e > 15 else 1)
            assert ix // 12 == expected_row


def test_relative_heading_wraps_to_half_open_interval():
    assert g.relative_heading(deg(-90), g.view_heading(12)) == pytest.approx(deg(-90))
    assert g.relative_heading(0.0, g.view_heading(21)) == pytest.approx(deg(90))   # agent faces 270°
    assert g.relative_heading(deg(-90), g.view_heading(18)) == pytest.approx(deg(90))  # -270° -> +90°
    assert g.relative_heading(math.pi, 0.0) == pytest.approx(math.pi)  # +180°, never -180°
    assert g.relative_heading(0.0, math.pi) == pytest.approx(math.pi)
    assert g.relative_heading(deg(10), deg(350)) == pytest.approx(deg(20))


def test_angle_feature_layout():
    feat = g.angle_feature(deg(90), deg(-30), repeat=32)
    assert feat.dtype == np.float32 and feat.shape == (128,)
    np.testing.assert_allclose(feat[:4], [1.0, 0.0, -0.5, math.sqrt(3) / 2], atol=1e-6)
    np.testing.assert_array_equal(feat[4:8], feat[:4])
