"""Per-view visual features: one reader interface over the formats VLN codebases ship.

Every store maps a key ``"{scan}_{viewpoint}"`` to a ``(36, D)`` float32 array (one row per discretized
view, docs/design.md §2). Formats:

- **HDF5** (the HAMT / DUET convention, and the CLIP image-embedding file the clip detector writes):
  one dataset per key, shape ``(36, D_file)``; readers slice ``[:, :D]``. The file's attributes (e.g. the
  ``model`` / ``weights`` that made it) are its ``provenance``.
- **R2R TSV** (``ResNet-152-imagenet.tsv``): tab-separated ``scanId, viewpointId, image_w, image_h, vfov,
  features`` with ``features`` the base64 of 36×D float32; no header (one is tolerated).

Stores are lazy and safe under DataLoader workers: file handles are opened on first use *in the process
that uses them* (a handle inherited through ``fork`` is never reused), and pickling a store carries only
its path and settings. The TSV reader indexes line offsets once and then reads single lines through a
memory map, so workers share the OS page cache instead of each copying the file.
"""

from __future__ import annotations

import base64
import functools
import mmap
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from syfis.errors import DataError
from syfis.world.geometry import NUM_VIEWS, angle_feature, view_elevation, view_heading, wrap_angle

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
TSV_FIELDS = ("scanId", "viewpointId", "image_w", "image_h", "vfov", "features")
ANGLE_REPEAT = 32
ANGLE_DIM = 4 * ANGLE_REPEAT


def feature_key(scan: str, viewpoint: str) -> str:
    return f"{scan}_{viewpoint}"


class FeatureStore:
    """Base class: ``store[key] -> (36, dim) float32``; ``key in store``; ``len(store)``; ``keys()``."""

    path: Path
    file_dim: int
    dim: int
    # What the file says about how it was made (HDF5 file attributes); a TSV carries nothing.
    provenance: dict[str, str]

    def _check_dim(self, dim: int | None) -> int:
        if dim is None:
            return self.file_dim
        if dim <= 0 or dim > self.file_dim:
            raise DataError(self.path, "", f"requested feature dimension {dim}, but the file holds "
                            f"{self.file_dim}-dimensional features",
                            f"use a dimension between 1 and {self.file_dim}")
        return dim

    def get(self, scan: str, viewpoint: str) -> np.ndarray:
        return self[feature_key(scan, viewpoint)]

    def has(self, scan: str, viewpoint: str) -> bool:
        return feature_key(scan, viewpoint) in self

    def __getitem__(self, key: str) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def __contains__(self, key: object) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError

    def keys(self) -> list[str]:  # pragma: no cover - abstract
        raise NotImplementedError

    def __len__(self) -> int:
        return len(self.keys())

    def __iter__(self) -> Iterator[str]:
        return iter(self.keys())

    def _missing(self, key: str) -> KeyError:
        return KeyError(f"{self.path}: no features for {key!r}")


class HDF5Features(FeatureStore):
    """HDF5 with one ``(36, D)`` dataset per ``"{scan}_{viewpoint}"``."""

    def __init__(self, path: str | Path, dim: int | None = None) -> None:
        import h5py

        self.path = Path(path)
        self._file = None
        self._pid = -1
        try:
            with h5py.File(self.path, "r") as f:
                keys = sorted(f.keys())
                if not keys:
                    raise DataError(self.path, "", "the HDF5 file holds no feature datasets",
                                    'expected one (36, D) dataset per "{scan}_{viewpoint}" key')
                shape = f[keys[0]].shape
                self.provenance = {str(k): _attr_text(v) for k, v in f.attrs.items()}
        except OSError as e:
            raise DataError(self.path, "", f"cannot read as HDF5: {e}") from None
        if len(shape) != 2 or shape[0] != NUM_VIEWS:
            raise DataError(self.path, keys[0], f"dataset has shape {tuple(shape)}, expected (36, D)")
        self._keys = keys
        self._key_set = frozenset(keys)
        self.file_dim = int(shape[1])
        self.dim = self._check_dim(dim)

    def _handle(self):
        import h5py

        if self._file is None or self._pid != os.getpid():
            self._file = h5py.File(self.path, "r")
            self._pid = os.getpid()
        return self._file

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._key_set:
            raise self._missing(key)
        ds = self._handle()[key]
        if ds.shape[0] != NUM_VIEWS or ds.shape[1] < self.dim:
            raise DataError(self.path, key,
                            f"dataset has shape {tuple(ds.shape)}, expected (36, >= {self.dim})")
        return np.asarray(ds[:, : self.dim], dtype=np.float32)

    def __contains__(self, key: object) -> bool:
        return key in self._key_set

    def keys(self) -> list[str]:
        return list(self._keys)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_file"] = None
        state["_pid"] = -1
        return state


class TSVFeatures(FeatureStore):
    """The R2R TSV of base64 float32 features, indexed once and read line by line from a memory map."""

    def __init__(self, path: str | Path, dim: int | None = None) -> None:
        self.path = Path(path)
        self.provenance = {}
        self._map: mmap.mmap | None = None
        self._pid = -1
        self._offsets: dict[str, tuple[int, int]] = {}
        file_dim = None
        try:
            with open(self.path, "rb") as fh:
                offset = 0
                for line_no, line in enumerate(fh, start=1):
                    start, offset = offset, offset + len(line)
                    if not line.strip():
                        continue
                    parts = line.rstrip(b"\r\n").split(b"\t")
                    if line_no == 1 and parts[0] == b"scanId":
                        continue  # a header row
                    if len(parts) != len(TSV_FIELDS):
                        raise DataError(self.path, f"line {line_no}", f"has {len(parts)} tab-separated "
                                        f"fields, expected {len(TSV_FIELDS)} ({', '.join(TSV_FIELDS)})")
                    key = feature_key(parts[0].decode(), parts[1].decode())
                    if file_dim is None:
                        file_dim = self._row_dim(parts[5], line_no)
                    self._offsets[key] = (start, len(line))
        except OSError as e:
            raise DataError(self.path, "", f"cannot read: {e}") from None
        if file_dim is None:
            raise DataError(self.path, "", "the TSV file holds no feature rows")
        self.file_dim = file_dim
        self.dim = self._check_dim(dim)
        self._keys = sorted(self._offsets)

    def _row_dim(self, encoded: bytes, line_no: int) -> int:
        n_bytes = len(encoded) * 3 // 4 - encoded[-2:].count(b"=")
        floats = n_bytes // 4
        if n_bytes % 4 or floats % NUM_VIEWS or floats == 0:
            raise DataError(self.path, f"line {line_no}", f"features decode to {n_bytes} bytes, not 36×D "
                            "float32 values")
        return floats // NUM_VIEWS

    def _mapped(self) -> mmap.mmap:
        if self._map is None or self._pid != os.getpid():
            with open(self.path, "rb") as fh:
                self._map = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
            self._pid = os.getpid()
        return self._map

    def __getitem__(self, key: str) -> np.ndarray:
        try:
            start, length = self._offsets[key]
        except KeyError:
            raise self._missing(key) from None
        line = self._mapped()[start : start + length]
        encoded = line.rstrip(b"\r\n").rsplit(b"\t", 1)[1]
        values = np.frombuffer(base64.b64decode(encoded), dtype=np.float32)
        if values.size != NUM_VIEWS * self.file_dim:
            raise DataError(self.path, key,
                            f"features hold {values.size} values, expected 36×{self.file_dim}")
        return values.reshape(NUM_VIEWS, self.file_dim)[:, : self.dim].copy()

    def __contains__(self, key: object) -> bool:
        return key in self._offsets

    def keys(self) -> list[str]:
        return list(self._keys)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_map"] = None
        state["_pid"] = -1
        return state


def _attr_text(value) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value.item()
    return str(value)


def open_features(path: str | Path, dim: int | None = None) -> FeatureStore:
    """Open a feature file by its content (HDF5 signature) or else its suffix (``.tsv``).

    ``dim`` keeps the first ``dim`` values of every view (all when None).
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "", "feature file not found",
                        "give an HDF5 (.h5) or R2R TSV (.tsv) feature file")
    with open(path, "rb") as fh:
        head = fh.read(4096)
    if head.startswith(HDF5_SIGNATURE):
        return HDF5Features(path, dim)
    if path.suffix.lower() in (".tsv", ".txt", ".csv") or b"\t" in head:
        return TSVFeatures(path, dim)
    raise DataError(path, "", "not a feature file: neither HDF5 nor tab-separated",
                    "features are HDF5 (\"{scan}_{viewpoint}\" -> (36, D)) or the R2R TSV")


def write_tsv_features(path: str | Path, features: dict[str, np.ndarray]) -> None:
    """Write ``{"scan_viewpoint": (36, D)}`` in the R2R TSV format (keys split at the first ``_``)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="ascii") as fh:
        for key in sorted(features):
            scan, viewpoint = key.split("_", 1)
            data = np.ascontiguousarray(features[key], dtype=np.float32)
            encoded = base64.b64encode(data.tobytes()).decode("ascii")
            fh.write(f"{scan}\t{viewpoint}\t640\t480\t60\t{encoded}\n")
    os.replace(tmp, path)


def write_hdf5_features(path: str | Path, features: dict[str, np.ndarray]) -> None:
    """Write ``{"scan_viewpoint": (36, D)}`` as HDF5, one dataset per key."""
    import h5py

    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        for key in sorted(features):
            f.create_dataset(key, data=np.asarray(features[key], dtype=np.float32))
    os.replace(tmp, path)


def view_angle_feature(view_ix: int, agent_view: int) -> np.ndarray:
    """Angle feature of view ``view_ix`` seen by an agent looking along ``agent_view``.

    Heading relative to the agent's heading (``view_heading(agent_view)``), elevation absolute.
    """
    rel = wrap_angle(view_heading(view_ix) - view_heading(agent_view))
    return angle_feature(rel, view_elevation(view_ix), repeat=ANGLE_REPEAT)


@functools.lru_cache(maxsize=1)
def view_angle_table() -> np.ndarray:
    """``table[agent_view, view_ix] = view_angle_feature(view_ix, agent_view)``: (36, 36, 128), read-only."""
    views = range(NUM_VIEWS)
    table = np.stack([np.stack([view_angle_feature(v, a) for v in views]) for a in views])
    table.setflags(write=False)
    return table
