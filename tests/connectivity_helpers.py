"""Writing small hand-made connectivity graphs and R2R files in the real formats, for unit tests."""

from __future__ import annotations

import json
from pathlib import Path


def pose_at(x: float, y: float, z: float) -> list[float]:
    """A 4×4 row-major camera-to-world pose with identity rotation and translation (x, y, z)."""
    return [1.0, 0.0, 0.0, x, 0.0, 1.0, 0.0, y, 0.0, 0.0, 1.0, z, 0.0, 0.0, 0.0, 1.0]


def connectivity_records(positions: dict[str, tuple[float, float, float]], edges: list[tuple[str, str]],
                         excluded: tuple[str, ...] = ()) -> list[dict]:
    """Records of a ``<scan>_connectivity.json``; ``edges`` are undirected, in file order of ``positions``."""
    ids = list(positions)
    linked = {(a, b) for a, b in edges} | {(b, a) for a, b in edges}
    records = []
    for vp in ids:
        x, y, z = positions[vp]
        records.append({
            "image_id": vp,
            "pose": pose_at(x, y, z),
            "included": vp not in excluded,
            "visible": [(vp, other) in linked for other in ids],
            "unobstructed": [(vp, other) in linked for other in ids],
            "height": 1.5,
        })
    return records


def write_graph(connectivity_dir: Path, scan: str, positions: dict[str, tuple[float, float, float]],
                edges: list[tuple[str, str]], excluded: tuple[str, ...] = ()) -> Path:
    connectivity_dir.mkdir(parents=True, exist_ok=True)
    path = connectivity_dir / f"{scan}_connectivity.json"
    path.write_text(json.dumps(connectivity_records(positions, edges, excluded)))
    return path


def write_json(path: Path, data: object) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1))
    return path
