"""Writing per-view image embeddings as HDF5: key ``"{scan}_{viewpoint}"`` → float32 array (36, D).

Rows of views that were never computed are NaN. The file's attributes name the model and weights that
made it, so embeddings of another model are refused instead of scored against the wrong text tower.
Writers append ``.npz`` parts beside the file and merge them (atomically) at the end of a run. Reading
goes through :func:`syfis.features.stores.open_features` like every other feature file.
"""

from __future__ import annotations

import os
import time
import uuid
from pathlib import Path

import numpy as np

from syfis.errors import DataError

ViewKey = tuple[str, str, int]
VIEWS = 36
LAYOUT = "key {scan}_{viewpoint} -> (36, D) float32; NaN rows = not computed"


def h5_key(scan: str, viewpoint: str) -> str:
    return f"{scan}_{viewpoint}"


def parts_dir(path: Path) -> Path:
    return path.with_name(path.name + ".parts")


class EmbeddingWriter:
    """Collects computed embeddings into parts; ``merge`` folds them into the HDF5 file."""

    def __init__(self, path: str | Path, embed_dim: int, model: str, weights: str, rank: int = 0,
                 attrs: dict | None = None) -> None:
        """``attrs``: more file attributes (``syfis features`` records its encoder and stage)."""
        self.path = Path(path)
        self.embed_dim, self.model, self.weights, self.rank = embed_dim, model, weights, rank
        self.attrs = dict(attrs or {})
        if self.path.exists():
            # Validates width and provenance before any work is done.
            from syfis.features.stores import open_features
            from syfis.landmarks.clip_features import check_provenance

            store = open_features(self.path)
            check_provenance(store, model, weights, explicit=True)
            if store.file_dim != embed_dim:
                raise DataError(self.path, "", f"holds {store.file_dim}-wide embeddings, this model writes "
                                f"{embed_dim}-wide ones", "write to another --write-embeddings file")

    def present(self) -> set[ViewKey]:
        """Views that already have an embedding in the file or in pending parts."""
        import h5py

        have: set[ViewKey] = set()
        if self.path.is_file():
            with h5py.File(self.path, "r") as f:
                for key in f:
                    rows = np.asarray(f[key])
                    scan, vp = _scan_vp(f[key], key)
                    have.update((scan, vp, ix) for ix in range(len(rows)) if not np.isnan(rows[ix]).any())
        for part in sorted(parts_dir(self.path).glob("*.npz")):
            keys, _ = _read_part(part)
            have.update(keys)
        return have

    def write_part(self, rows: dict[ViewKey, np.ndarray]) -> None:
        if not rows:
            return
        pdir = parts_dir(self.path)
        pdir.mkdir(parents=True, exist_ok=True)
        keys = sorted(rows)
        name = f"r{self.rank:04d}-{time.time_ns():020d}-{uuid.uuid4().hex[:8]}"  # sorts by writing time
        tmp = pdir / f".{name}.tmp.npz"
        np.savez(tmp, scan=np.array([k[0] for k in keys]), viewpoint=np.array([k[1] for k in keys]),
                 ix=np.array([k[2] for k in keys], dtype=np.int16),
                 emb=np.stack([rows[k] for k in keys]).astype(np.float32))
        os.replace(tmp, pdir / f"{name}.npz")

    def merge(self) -> int:
        """Fold pending parts into the file (written to a temporary name, then renamed); rows written."""
        import h5py

        parts = sorted(parts_dir(self.path).glob("*.npz"))
        if not parts:
            return 0
        new: dict[str, dict[int, np.ndarray]] = {}
        names: dict[str, tuple[str, str]] = {}
        for part in parts:
            keys, emb = _read_part(part)
            for (scan, vp, ix), row in zip(keys, emb, strict=True):
                new.setdefault(h5_key(scan, vp), {})[ix] = row
                names[h5_key(scan, vp)] = (scan, vp)
        tmp = self.path.with_name(f".{self.path.name}.{uuid.uuid4().hex[:8]}.tmp")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            with h5py.File(tmp, "w") as out:
                out.attrs.update({"model": self.model, "weights": self.weights, "embed_dim": self.embed_dim,
                                  "layout": LAYOUT, **self.attrs})
                old = h5py.File(self.path, "r") if self.path.is_file() else None
                try:
                    for key in sorted(set(new) | set(old.keys() if old else ())):
                        block = (np.asarray(old[key], dtype=np.float32) if old is not None and key in old
                                 else np.full((VIEWS, self.embed_dim), np.nan, np.float32))
                        for ix, row in new.get(key, {}).items():
                            block[ix] = row
                        scan, vp = names[key] if key in names else _scan_vp(old[key], key)
                        data = out.create_dataset(key, data=block)
                        data.attrs.update({"scan": scan, "viewpoint": vp})
                finally:
                    if old is not None:
                        old.close()
            os.replace(tmp, self.path)
        finally:
            if tmp.exists():
                tmp.unlink()
        for part in parts:
            part.unlink(missing_ok=True)
        return sum(len(v) for v in new.values())


def _scan_vp(dataset, key: str) -> tuple[str, str]:
    """The (scan, viewpoint) of a dataset: from its attributes, else split at the first ``_``."""
    if "scan" in dataset.attrs and "viewpoint" in dataset.attrs:
        return str(dataset.attrs["scan"]), str(dataset.attrs["viewpoint"])
    scan, _, vp = key.partition("_")
    return scan, vp


def _read_part(part: Path) -> tuple[list[ViewKey], np.ndarray]:
    with np.load(part) as z:
        keys = [(str(s), str(v), int(i)) for s, v, i in zip(z["scan"], z["viewpoint"], z["ix"], strict=True)]
        return keys, np.asarray(z["emb"])
