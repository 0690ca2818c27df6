"""The data-directory layout (the layout of a ``syfis download r2r`` folder and of ../shared/data).

```
DIR/connectivity/<scan>_connectivity.json   navigation graphs (required)
DIR/r2r/R2R_<split>.json                    R2R-schema episodes
DIR/fgr2r/FGR2R_<split>.json                FG-R2R (optional)
DIR/r4r/R4R_<split>.json                    R4R (optional; `syfis derive r4r`)
DIR/r4r/FGR4R_<split>.json                  FG-R2R chunks carried onto R4R (optional; with FG-R2R)
DIR/r2r_last/R2R-Last_<split>.json          R2R-Last (optional; `syfis derive r2r-last`)
DIR/reverie_bbox/<scan>_<viewpoint>.json    per-view object annotations (optional)
DIR/views/<scan>/<viewpoint>/<ix>.(jpg|png) view images (optional; mp3d_views/views36 also searched)
DIR/features/*.h5 | *.tsv                   per-view visual features (optional)
```
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from syfis.errors import DataError
from syfis.world.graph import GraphStore

R2R_SPLITS = ("train", "val_seen", "val_unseen", "test")
# the navigation benchmarks of the paper (Tables 2-3): R2R and the two derived from it
DATASETS = ("r2r", "r4r", "r2r-last")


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

    def r4r_file(self, split: str) -> Path:
        return self.root / "r4r" / f"R4R_{split}.json"

    def fgr4r_file(self, split: str) -> Path:
        return self.root / "r4r" / f"FGR4R_{split}.json"

    def r2r_last_file(self, split: str) -> Path:
        return self.root / "r2r_last" / f"R2R-Last_{split}.json"

    def episodes_file(self, dataset: str, split: str) -> Path:
        """The episode file of ``dataset`` (one of :data:`DATASETS`) for ``split``."""
        if dataset == "r2r":
            return self.r2r_file(split)
        if dataset == "r4r":
            return self.r4r_file(split)
        if dataset == "r2r-last":
            return self.r2r_last_file(split)
        raise DataError(self.root, "", f"unknown dataset {dataset!r}", f"choose one of {', '.join(DATASETS)}")

    def fg_file(self, dataset: str, split: str) -> Path | None:
        """The FG sub-instruction file of ``dataset`` (R2R-Last has none: one sentence, one chunk)."""
        if dataset == "r2r":
            return self.fgr2r_file(split)
        if dataset == "r4r":
            return self.fgr4r_file(split)
        return None

    def fg_beside(self, episodes: Path) -> Path | None:
        """The FG file of an episode file: the dataset's own, else ``FG<name>`` in the same folder (what
        `syfis derive r4r --out DIR/R4R_x.json` writes); None when there is none."""
        target = Path(episodes).resolve()
        for dataset in DATASETS:
            for split in self.splits():
                if target == self.episodes_file(dataset, split).resolve():
                    fg = self.fg_file(dataset, split)
                    return fg if fg is not None and fg.is_file() else None
        beside = Path(episodes).with_name("FG" + Path(episodes).name)
        return beside if beside.is_file() else None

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
