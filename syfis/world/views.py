"""Locating discretized view images: ``<scan>/<viewpoint>/<ix>.(jpg|png)``.

Matterport3D skybox exports also name the folder ``<viewpoint>_rgb`` (its sibling without the suffix
holds semantic labels); both are accepted.
"""

from __future__ import annotations

from pathlib import Path

IMAGE_SUFFIXES = (".jpg", ".png", ".jpeg")


def view_image_path(views_dir: str | Path, scan: str, viewpoint: str, ix: int) -> Path | None:
    """The image file of view ``ix`` or None when the folder has no image for it."""
    base = Path(views_dir) / scan
    # ``_rgb`` first: where both exist, the plain folder holds the semantic-label images.
    for folder in (base / f"{viewpoint}_rgb", base / viewpoint):
        for suffix in IMAGE_SUFFIXES:
            candidate = folder / f"{ix}{suffix}"
            if candidate.is_file():
                return candidate
    return None


def viewpoints_with_images(views_dir: str | Path) -> list[tuple[str, str]]:
    """(scan, viewpoint) pairs that have a view folder, sorted."""
    root = Path(views_dir)
    found = set()
    for folder in root.glob("*/*"):
        if folder.is_dir() and any(folder.glob("0.*")):
            vp = folder.name[:-4] if folder.name.endswith("_rgb") else folder.name
            found.add((folder.parent.name, vp))
    return sorted(found)
