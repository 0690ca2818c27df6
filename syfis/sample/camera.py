"""Pinhole projection of boxes into the 36 discretized views (640×480, VFOV 60°).

View ``ix`` looks along heading 30°·(ix mod 12) (0 = +y, clockwise) and elevation 30°·(ix div 12 − 1).
Its camera axes are: forward f = (sin h cos e, cos h cos e, sin e), right r = (cos h, −sin h, 0),
up u = r × f. A point d (relative to the camera) lands at pixel
(W/2 + F·(d·r)/(d·f), H/2 − F·(d·u)/(d·f)) with focal length F = (H/2) / tan(VFOV/2).
"""

from __future__ import annotations

import math

import numpy as np

from syfis.world import geometry

WIDTH = geometry.IMAGE_WIDTH
HEIGHT = geometry.IMAGE_HEIGHT
FOCAL = (HEIGHT / 2) / math.tan(geometry.VFOV / 2)
NEAR = 0.05
_EDGES = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]  # 12 box edges
_EDGE_A = np.array([a for a, _ in _EDGES])
_EDGE_B = np.array([b for _, b in _EDGES])


def view_axes() -> np.ndarray:
    """(36, 3, 3) array: for each view, the rows right, up, forward."""
    axes = np.zeros((geometry.NUM_VIEWS, 3, 3))
    for ix in range(geometry.NUM_VIEWS):
        h, e = geometry.view_heading(ix), geometry.view_elevation(ix)
        f = np.array([math.sin(h) * math.cos(e), math.cos(h) * math.cos(e), math.sin(e)])
        r = np.array([math.cos(h), -math.sin(h), 0.0])
        axes[ix] = (r, np.cross(r, f), f)
    return axes


VIEW_AXES = view_axes()


def box_corners(center: tuple[float, float, float], size: tuple[float, float, float]) -> np.ndarray:
    """(8, 3) corners; corner k has offset sign −/+ on x, y, z from bits 2, 1, 0 of k."""
    c = np.asarray(center, dtype=np.float64)
    half = np.asarray(size, dtype=np.float64) / 2
    signs = np.array([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)]) * 2 - 1
    return c + signs * half


def project_box(
    camera: tuple[float, float, float], center: tuple[float, float, float], size: tuple[float, float, float]
) -> list[tuple[int, tuple[int, int, int, int]]]:
    """The views in which the box appears, with its 2-D box ``(x, y, w, h)`` in integer pixels.

    The box is clipped against the near plane edge by edge, so boxes that extend behind the camera
    project correctly; the 2-D box is then clipped to the image. Views where less than 2×2 pixels
    remain are left out.
    """
    return project_boxes(camera, [center], [size])[0]


def project_boxes(
    camera: tuple[float, float, float], centers: list, sizes: list
) -> list[list[tuple[int, tuple[int, int, int, int]]]]:
    """:func:`project_box` for many boxes seen from one camera at once."""
    m = len(centers)
    if m == 0:
        return []
    corners = np.stack([box_corners(c, s) for c, s in zip(centers, sizes, strict=True)])  # (M, 8, 3)
    rel = corners - np.asarray(camera, dtype=np.float64)
    cam = np.einsum("vij,mkj->vmki", VIEW_AXES, rel)  # (36, M, 8, 3): right, up, forward per corner
    z = cam[..., 2]
    za, zb = z[..., _EDGE_A], z[..., _EDGE_B]  # (36, M, 12)
    crosses = (za > NEAR) != (zb > NEAR)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(crosses, (NEAR - za) / (zb - za), 0.0)
    ca, cb = cam[:, :, _EDGE_A], cam[:, :, _EDGE_B]
    cut = ca + t[..., None] * (cb - ca)  # where the edges meet the near plane
    pts = np.concatenate([cam, cut], axis=2)  # (36, M, 20, 3)
    keep = np.concatenate([z > NEAR, crosses], axis=2)
    depth = np.where(keep, pts[..., 2], 1.0)
    u = WIDTH / 2 + FOCAL * pts[..., 0] / depth
    v = HEIGHT / 2 - FOCAL * pts[..., 1] / depth
    # empty views get inf extents; replace them before rounding so the casts stay finite
    x0 = np.maximum(np.where(keep, u, np.inf).min(axis=2), 0.0)
    x1 = np.minimum(np.where(keep, u, -np.inf).max(axis=2), float(WIDTH))
    y0 = np.maximum(np.where(keep, v, np.inf).min(axis=2), 0.0)
    y1 = np.minimum(np.where(keep, v, -np.inf).max(axis=2), float(HEIGHT))
    seen = (x1 - x0 >= 2) & (y1 - y0 >= 2)  # (36, M)
    x0, x1, y0, y1 = (np.where(seen, a, 0.0) for a in (x0, x1, y0, y1))
    bx0, by0 = np.floor(x0).astype(int).tolist(), np.floor(y0).astype(int).tolist()
    bx1, by1 = np.ceil(x1).astype(int).tolist(), np.ceil(y1).astype(int).tolist()
    out: list[list[tuple[int, tuple[int, int, int, int]]]] = [[] for _ in range(m)]
    for ix, k in zip(*(a.tolist() for a in np.nonzero(seen)), strict=True):
        out[k].append((ix, (bx0[ix][k], by0[ix][k], bx1[ix][k] - bx0[ix][k], by1[ix][k] - by0[ix][k])))
    return out
