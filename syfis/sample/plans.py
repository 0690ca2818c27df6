"""Floor-plan pictures of the sample houses (``plans/<scan>.png``): rooms, doors, objects, viewpoints and
navigation edges, one panel per floor — to see what the generator made."""

from __future__ import annotations

import os
from pathlib import Path

from syfis.sample.house import House

_VIEWPOINT_COLOURS = {"room": "tab:blue", "door": "tab:green", "stair": "tab:red"}


def write_floor_plan(path: Path, house: House) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plan = house.plan
    fig, axes = plt.subplots(1, 2, figsize=(15, 5.5))
    for floor, ax in enumerate(axes):
        for region in plan.regions:
            if region.floor == floor:
                r = region.rect
                ax.add_patch(plt.Rectangle((r.x0, r.y0), r.width, r.depth, fill=False, lw=2, color="black"))
                ax.text(*r.center, region.kind, ha="center", va="center", fontsize=9, color="dimgray")
        for o in plan.openings:
            if o.floor == floor:
                xs, ys = ([o.lo, o.hi], [o.at, o.at]) if o.axis == "x" else ([o.at, o.at], [o.lo, o.hi])
                ax.plot(xs, ys, color="white", lw=4, solid_capstyle="butt")
        for obj in house.objects:
            if plan.region(obj.region).floor == floor and obj.name != "door":
                x0, y0, x1, y1 = obj.footprint()
                ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, alpha=0.3, color="tab:orange"))
                ax.text(obj.center[0], obj.center[1], obj.name.replace("#", " "), fontsize=5, ha="center")
        vps = house.viewpoints
        for i, j in sorted(house.edges):
            a, b = vps[i], vps[j]
            if floor in (a.floor, b.floor) and a.included and b.included:
                ax.plot([a.x, b.x], [a.y, b.y], color="tab:blue", lw=0.5, alpha=0.6)
        for vp in vps:
            if vp.floor == floor or vp.kind == "stair":
                ax.plot(
                    vp.x, vp.y, "o", ms=4, color=_VIEWPOINT_COLOURS[vp.kind] if vp.included else "lightgray"
                )
        ax.set_aspect("equal")
        ax.set_title(f"{house.scan} — floor {floor} (z = {3 * floor} m)")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp")
    fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)
    os.replace(tmp, path)


def write_floor_plans(folder: Path, houses: list[House]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for house in houses:
        write_floor_plan(folder / f"{house.scan}.png", house)
