"""Cheap view images of the sample world: flat walls, floor and ceiling in the room's colours, and each
annotated object as a rectangle of its class colour, drawn far to near. 640×480 palette PNG, PIL only.

The images exist so that image-based stages (the CLIP landmark detector, image loaders) have real
files to read; they carry the same information as the annotations.
"""

from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path

from syfis.sample.camera import FOCAL, HEIGHT, WIDTH
from syfis.sample.house import House
from syfis.world import geometry


def class_colour(name: str) -> tuple[int, int, int]:
    """A fixed, saturated colour per name (the same in every house and run)."""
    d = hashlib.blake2b(name.encode(), digest_size=3).digest()
    return (64 + d[0] % 192, 64 + d[1] % 192, 64 + d[2] % 192)


def _room_colours(kind: str) -> tuple[tuple[int, int, int], tuple[int, int, int], tuple[int, int, int]]:
    r, g, b = class_colour("room:" + kind)
    wall = (150 + r % 100, 150 + g % 100, 150 + b % 100)
    floor = (r // 2, g // 2, b // 2)
    ceiling = tuple(min(255, c + 40) for c in wall)
    return wall, floor, ceiling


def render_view(kind: str, ix: int, boxes: list[tuple[str, tuple[int, int, int, int]]]):
    """One view: ``boxes`` are (name, (x, y, w, h)) ordered far to near.

    Drawn in palette mode ("P", a few dozen colours): a third of the work of RGB, and an eighth of
    the encoding time. Readers convert to RGB as they do for any image.
    """
    from PIL import Image, ImageDraw

    wall, floor, ceiling = _room_colours(kind)
    palette = [wall, floor, ceiling]
    img = Image.new("P", (WIDTH, HEIGHT), 0)
    draw = ImageDraw.Draw(img)
    elevation = geometry.view_elevation(ix)
    # the horizon lies at v = H/2 + F·tan(elevation); the ceiling line ~1.5 m above eye level, 3 m away
    horizon = HEIGHT / 2 + FOCAL * math.tan(elevation)
    if horizon < HEIGHT:
        draw.rectangle([0, max(0, int(horizon)), WIDTH, HEIGHT], fill=1)
    ceiling_line = HEIGHT / 2 - FOCAL * math.tan(math.atan2(1.5, 3.0) - elevation)
    if ceiling_line > 0:
        draw.rectangle([0, 0, WIDTH, min(HEIGHT, int(ceiling_line))], fill=2)
    for name, (x, y, w, h) in boxes[:126]:
        colour = class_colour(name)
        palette += [colour, tuple(c // 2 for c in colour)]
        draw.rectangle([x, y, x + w - 1, y + h - 1], fill=len(palette) - 2, outline=len(palette) - 1, width=2)
    img.putpalette([c for rgb in palette for c in rgb])
    return img


def write_view_images(
    views_dir: Path, houses: list[House], annotations: dict[str, dict[str, dict]], progress: bool = False
) -> None:
    """``views/<scan>/<viewpoint>/<ix>.png`` for every included viewpoint of every house."""
    from rich.progress import Progress

    total = sum(len(annotations[h.scan]) for h in houses)
    with Progress(disable=not progress, transient=True) as bar:
        task = bar.add_task("rendering sample views", total=total)
        for house in houses:
            objects = {o.oid: o for o in house.objects}
            for vp in house.viewpoints:
                if not vp.included:
                    continue
                folder = views_dir / house.scan / vp.vid
                folder.mkdir(parents=True, exist_ok=True)
                per_view: dict[int, list[tuple[float, str, tuple[int, int, int, int]]]] = {}
                for oid, rec in annotations[house.scan][vp.vid].items():
                    o = objects[oid]
                    dist = math.dist(o.center, vp.position)
                    for ix, box in zip(rec["visible_pos"], rec["bbox2d"], strict=True):
                        per_view.setdefault(ix, []).append((dist, rec["name"], tuple(box)))
                kind = house.region_of(vp).kind
                for ix in range(geometry.NUM_VIEWS):
                    drawn = sorted(per_view.get(ix, []), key=lambda t: (-t[0], t[1]))
                    img = render_view(kind, ix, [(name, box) for _, name, box in drawn])
                    tmp = folder / f".{ix}.png.tmp"
                    img.save(tmp, format="PNG", compress_level=1)
                    os.replace(tmp, folder / f"{ix}.png")
                bar.advance(task)
