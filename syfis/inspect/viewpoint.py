"""One viewpoint's 36 views for the report: where its images are, what the build's detector saw in them.

`syfis inspect --viewpoint VP` shows this panorama whether or not the dataset has a step at VP: a
viewpoint whose views carry no landmark has all its steps dropped (``target_view_has_no_landmarks``),
and the panel shows why.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from syfis.inspect.dataset import DatasetInfo


@dataclass
class ViewpointPanel:
    scan: str
    viewpoint: str
    steps: int  # rows of the dataset at this viewpoint
    labels: dict[int, list[str]] | None = None  # per view index, from the build's landmark table
    marked: dict[int, str] = field(default_factory=dict)  # view index -> "target" | "candidate"


def find_scan(views_dirs: list[Path], viewpoint: str) -> str | None:
    """The scan whose view folder holds ``viewpoint`` (``<scan>/<vp>`` or ``<scan>/<vp>_rgb``)."""
    for root in views_dirs:
        for name in (f"{viewpoint}_rgb", viewpoint):
            for folder in sorted(root.glob(f"*/{name}")):
                if folder.is_dir():
                    return folder.parent.name
    return None


def landmark_tables(info: DatasetInfo | None, out: Path) -> list[Path]:
    """The landmark tables the build recorded (config ``landmark_table``), else OUT/landmarks/*.parquet."""
    found: list[Path] = []
    for split in info.splits.values() if info is not None else ():
        value = split.config.get("landmark_table")
        if isinstance(value, str) and Path(value).is_file() and Path(value) not in found:
            found.append(Path(value))
    return found or sorted((out / "landmarks").glob("*.parquet"))


def view_labels(tables: list[Path], scan: str, viewpoint: str) -> dict[int, list[str]] | None:
    """Labels per view of one viewpoint from landmark tables (``scan, viewpoint, ix, labels``)."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    labels: dict[int, list[str]] = {}
    seen = False
    for path in tables:
        table = pq.read_table(path, columns=["scan", "viewpoint", "ix", "labels"])
        mask = pc.and_(pc.equal(table.column("scan"), scan), pc.equal(table.column("viewpoint"), viewpoint))
        for row in table.filter(mask).to_pylist():
            seen = True
            labels.setdefault(int(row["ix"]), list(row["labels"] or []))
    return labels if seen else None


def build_panel(
    table, views_dirs: list[Path], viewpoint: str, info: DatasetInfo | None, out: Path
) -> ViewpointPanel | None:
    """The panel of ``viewpoint``; None when neither the dataset nor the views folders know it."""
    import pyarrow.compute as pc

    at = table.filter(pc.equal(table.column("viewpoint"), viewpoint))
    scan = at.column("scan")[0].as_py() if at.num_rows else find_scan(views_dirs, viewpoint)
    if scan is None:
        return None
    panel = ViewpointPanel(
        scan, viewpoint, at.num_rows, view_labels(landmark_tables(info, out), scan, viewpoint)
    )
    for row in at.select(["candidate_views", "target_view"]).to_pylist():
        for ix in row["candidate_views"] or []:
            panel.marked.setdefault(int(ix), "candidate")
        panel.marked[int(row["target_view"])] = "target"
    return panel
