"""The data-directory layout (the layout of a ``syfis download r2r`` folder and of ../shared/data).

```
DIR/connectivity/<scan>_connectivity.json   navigation graphs (required)
DIR/r2r/R2R_<split>.json                    R2R-schema episodes
DIR/fgr2r/FGR2R_<split>.json                FG-R2R (optional)
DIR/reverie_bbox/<scan>_<viewpoint>.json    per-view object annotations (optional)
DIR/views/<scan>/<viewpoint>/<ix>.(jpg|png) view images (optional; mp3d_views/views36 also searched)
DIR/features/*.h5 | *.tsv                   per-view visual features (optional)
```
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from syfis.errors import DataError
from syfis.graph import GraphStore

R2R_SPLITS = ("train", "val_seen", "val_unseen", "test")


@dataclass(frozen=True)
class DataDir:
    root: Path

    @classmethod
    def open(cls, root: str | Path) -> DataDir:
        root = Path(root)
        if not (root / "connectivity").is_dir():
            raise DataError(root, "", "not a syfis data dir: it has no connectivity/ folder",
                            "get the data with `syfis download r2r --to DIR`, or omit --data-dir "
                            "to use the built-in sample world")
        return cls(root)

    @property
    def connectivity_dir(self) -> Path:
        return self.root / "connectivity"

    def graphs(self) -> GraphStore:
        return GraphStore(self.connectivity_dir)

    def r2r_file(self, split: str) -> Path:
        return self.root / "r2r" / f"R2R_{split}.json"

    def splits(self) -> list[str]:
        """Splits that have an R2R file, R2R's own first, then any others alphabetically."""
        found = {p.name[len("R2R_"):-len(".json")] for p in (self.root / "r2r").glob("R2R_*.json")}
        return [s for s in R2R_SPLITS if s in found] + sorted(found - set(R2R_SPLITS))

    def fgr2r_file(self, split: str) -> Path:
        return self.root / "fgr2r" / f"FGR2R_{split}.json"

    @property
    def annotations_dir(self) -> Path:
        return self.root / "reverie_bbox"

    def views_dirs(self) -> list[Path]:
        """Existing view-image folders, most specific first."""
        dirs = [self.root / "views", self.root / "mp3d_views" / "views36"]
        return [d for d in dirs if d.is_dir()]

    @property
    def features_dir(self) -> Path:
        return self.root / "features"
