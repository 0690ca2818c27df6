"""Confusion-matrix heatmaps of move categories against human sub-instructions."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from syfis.motion.rules import CATEGORIES


def save_confusion_png(agreement: dict, out: str | Path) -> Path:
    """Two heatmaps (first move, any move), colours by row share, cells labelled with counts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8), constrained_layout=True)
    panels = (("first_move", "first move of the chunk"), ("any_move", "any move of the chunk"))
    for ax, (key, title) in zip(axes, panels, strict=True):
        conf = np.asarray(agreement[key]["confusion"], dtype=float)
        share = conf / np.maximum(conf.sum(axis=1, keepdims=True), 1)
        image = ax.imshow(share, cmap="Blues", vmin=0.0, vmax=1.0)
        for i in range(len(CATEGORIES)):
            for j in range(len(CATEGORIES)):
                ax.text(j, i, str(int(conf[i, j])), ha="center", va="center", fontsize=8,
                        color="white" if share[i, j] > 0.55 else "black")
        ax.set_xticks(range(len(CATEGORIES)), CATEGORIES, rotation=45, ha="right")
        ax.set_yticks(range(len(CATEGORIES)), CATEGORIES)
        ax.set_xlabel("rule category")
        ax.set_ylabel("human sub-instruction")
        summary = agreement[key]
        ax.set_title(f"{title}\naccuracy {summary['accuracy']:.3f}, "
                     f"macro recall {summary['macro_recall']:.3f}", fontsize=10)
    fig.colorbar(image, ax=axes, shrink=0.8, label="share of the row")
    rule = agreement["rule"]
    thresholds = ("" if rule == "reference"
                  else f" θh={agreement['theta_h_deg']:g}° θe={agreement['theta_e_deg']:g}°")
    fig.suptitle(f"move categories vs FG-R2R: rule {rule}{thresholds}")
    tmp = out.with_name(out.stem + ".tmp" + out.suffix)
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, out)
    return out
