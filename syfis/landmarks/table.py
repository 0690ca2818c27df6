"""The cached landmark table: top-k labels and scores per view, one Parquet file plus pending parts.

Layout of a table at ``PATH``::

    PATH                       the merged table (written to a temporary name, then renamed)
    PATH.parts/*.parquet       chunks appended by runs that have not been merged yet

Every file carries the detector id (JSON) in its schema metadata. Reading merges the main file with
the parts, so an interrupted run loses at most the chunk it was writing; a file from another detector
is an error, never silently mixed in.
"""

from __future__ import annotations

import json
import os
import sys
import time
import uuid
from collections.abc import Iterable
from pathlib import Path

from syfis.errors import DataError

ViewKey = tuple[str, str, int]
Detection = tuple[tuple[str, ...], tuple[float, ...]]

DETECTOR_ID_KEY = b"syfis.detector_id"
TABLE_VERSION_KEY = b"syfis.landmark_table_version"
TABLE_VERSION = "1"
COLUMNS = ("scan", "viewpoint", "ix", "labels", "scores")


# the flag that names a table differs by verb: say both, the user may be running either
OTHER_TABLE = "point `syfis build --landmark-table` (or `syfis landmarks --table`) at another file"
OTHER_TABLE_HINT = f"{OTHER_TABLE} for this detector, or delete the old table to recompute"

def parts_dir(path: str | Path) -> Path:
    path = Path(path)
    return path.with_name(path.name + ".parts")


def describe_id_difference(a: dict, b: dict) -> str:
    keys = sorted(set(a) | set(b))
    diffs = [f"{k} {a.get(k)!r} there, {b.get(k)!r} here" for k in keys if a.get(k) != b.get(k)]
    return "; ".join(diffs) or "(ids differ)"


class LandmarkTable:
    """Detections keyed by view ``(scan, viewpoint, ix)``, held in a dict for fast lookups.

    ``lookup`` returns None for a view that was never detected and empty tuples for a view that was
    detected and shows no landmark.
    """

    def __init__(self, detector_id: dict, rows: dict[ViewKey, Detection] | None = None) -> None:
        self.detector_id = dict(detector_id)
        self.rows: dict[ViewKey, Detection] = rows if rows is not None else {}

    def lookup(self, scan: str, viewpoint: str, ix: int) -> Detection | None:
        return self.rows.get((scan, viewpoint, ix))

    def __len__(self) -> int:
        return len(self.rows)

    def __contains__(self, key: object) -> bool:
        return key in self.rows

    def keys(self) -> list[ViewKey]:
        return sorted(self.rows)

    def add(self, key: ViewKey, labels: Iterable[str], scores: Iterable[float]) -> None:
        self.rows.setdefault(key, (tuple(labels), tuple(float(s) for s in scores)))

    # --- reading ------------------------------------------------------------------------------

    @classmethod
    def read(cls, path: str | Path, only: Iterable[ViewKey] | None = None) -> LandmarkTable:
        """Read a table (main file and pending parts). A missing table is a :class:`DataError`.

        With ``only``, just those views' rows become Python objects (a build looks up a fraction of
        an all-views table; the filtering is done in Arrow).
        """
        table = read_table_if_present(path, only=only)
        if table is None:
            raise DataError(path, "", "no landmark table here",
                            "make it with `syfis landmarks --table PATH ...`")
        return table

    def to_arrow(self):
        import pyarrow as pa

        keys = sorted(self.rows)
        detections = [self.rows[k] for k in keys]
        labels = [d[0] for d in detections]
        arrays = [
            pa.array([k[0] for k in keys], pa.string()),
            pa.array([k[1] for k in keys], pa.string()),
            pa.array([k[2] for k in keys], pa.int16()),
            _list_array(labels, pa.string()),
            _list_array([d[1] for d in detections], pa.float32()),
        ]
        return pa.Table.from_arrays(arrays, schema=table_schema(self.detector_id))


def _list_array(lists: list[tuple], value_type):
    """A list array from per-row tuples via one flat array and offsets (no per-row Arrow conversion)."""
    import itertools

    import numpy as np
    import pyarrow as pa

    offsets = np.zeros(len(lists) + 1, dtype=np.int32)
    np.cumsum(np.fromiter(map(len, lists), dtype=np.int32, count=len(lists)), out=offsets[1:])
    flat = pa.array(list(itertools.chain.from_iterable(lists)), value_type)
    return pa.ListArray.from_arrays(pa.array(offsets), flat, type=pa.list_(value_type))


def table_schema(detector_id: dict):
    import pyarrow as pa

    fields = [
        pa.field("scan", pa.string(), nullable=False),
        pa.field("viewpoint", pa.string(), nullable=False),
        pa.field("ix", pa.int16(), nullable=False),
        pa.field("labels", pa.list_(pa.string())),
        pa.field("scores", pa.list_(pa.float32())),
    ]
    metadata = {DETECTOR_ID_KEY: json.dumps(detector_id, sort_keys=True).encode("utf-8"),
                TABLE_VERSION_KEY: TABLE_VERSION.encode()}
    return pa.schema(fields, metadata=metadata)


def _table_files(path: Path) -> list[Path]:
    files = [path] if path.is_file() else []
    pdir = parts_dir(path)
    if pdir.is_dir():
        files += sorted(p for p in pdir.glob("*.parquet") if p.is_file())
    return files


def _read_file(file: Path):
    import pyarrow.parquet as pq

    try:
        data = pq.read_table(file)
    except Exception as e:  # pyarrow raises several unrelated types for a damaged file
        raise DataError(file, "", f"not a readable Parquet landmark table: {e}",
                        "delete it to recompute those views") from None
    meta = data.schema.metadata or {}
    if DETECTOR_ID_KEY not in meta:
        raise DataError(file, "", "Parquet file has no syfis detector id in its metadata",
                        "it was not written by `syfis landmarks`; " + OTHER_TABLE)
    missing = [c for c in COLUMNS if c not in data.column_names]
    if missing:
        raise DataError(file, "", f"landmark table lacks columns {missing}")
    return json.loads(meta[DETECTOR_ID_KEY]), data


def _rows_of(data, rows: dict[ViewKey, Detection], interned: dict[str, str]) -> None:
    """Add the rows of one file to ``rows`` (a view already there wins), strings shared across rows."""
    import numpy as np
    import pyarrow.compute as pc

    def strings(column) -> list[str]:
        # Dictionary-encode: each distinct string becomes one (interned) Python object.
        if hasattr(column, "combine_chunks"):
            column = column.combine_chunks()
        encoded = pc.dictionary_encode(column)
        words = [interned.setdefault(w, sys.intern(w)) for w in encoded.dictionary.to_pylist()]
        return [words[i] for i in encoded.indices.to_numpy(zero_copy_only=False)]

    def lists(column, convert) -> list[tuple]:
        column = column.combine_chunks()
        offsets = column.offsets.to_numpy()
        values = convert(column.values)
        # A null list reads as no labels.
        valid = column.is_valid().to_numpy(zero_copy_only=False) if column.null_count else None
        widths = np.diff(offsets)
        if len(widths) and (widths == widths[0]).all() and valid is None and offsets[0] == 0:
            k = int(widths[0])  # the usual case: k labels per view
            return [tuple(values[i:i + k]) for i in range(0, k * len(widths), k)]
        return [tuple(values[a:b]) if valid is None or valid[n] else ()
                for n, (a, b) in enumerate(zip(offsets[:-1], offsets[1:], strict=True))]

    def label_values(array) -> list[str]:
        return strings(array) if len(array) else []

    keys = zip(strings(data.column("scan")), strings(data.column("viewpoint")),
               data.column("ix").to_numpy().tolist(), strict=True)
    labels = lists(data.column("labels"), label_values)
    scores = lists(data.column("scores"), lambda a: a.to_numpy(zero_copy_only=False).tolist())
    for key, labs, scs in zip(keys, labels, scores, strict=True):
        rows.setdefault(key, (labs, scs))


def read_table_if_present(path: str | Path, expected_id: dict | None = None,
                          only: Iterable[ViewKey] | None = None) -> LandmarkTable | None:
    """The table at ``path`` (main file + parts), or None when there is none.

    With ``expected_id`` every file must carry exactly that detector id; with ``only``, only the rows
    of those views are read (:func:`_only_views`).
    """
    path = Path(path)
    files = _table_files(path)
    if not files:
        return None
    detector_id = expected_id
    rows: dict[ViewKey, Detection] = {}
    interned: dict[str, str] = {}
    for file in files:
        file_id, data = _read_file(file)
        if detector_id is None:
            detector_id = file_id
        elif file_id != detector_id:
            raise DataError(file, "", "landmark table made by a different detector: "
                            + describe_id_difference(file_id, detector_id),
                            OTHER_TABLE_HINT)
        _rows_of(data if only is None else _only_views(data, only), rows, interned)
    return LandmarkTable(detector_id, rows)


def _only_views(data, views: Iterable[ViewKey]):
    """The rows of ``data`` (an Arrow table of this format) whose view is among ``views``.

    Each view becomes one "scan/viewpoint/ix" key, matched with Arrow's hash set at C speed. A "/"
    inside a name can only let an extra row through, never hold a wanted one back: lookups stay exact.
    """
    import pyarrow as pa
    import pyarrow.compute as pc

    wanted = pa.array([f"{scan}/{vp}/{ix}" for scan, vp, ix in views], pa.string())
    keys = pc.binary_join_element_wise(data.column("scan"), data.column("viewpoint"),
                                       pc.cast(data.column("ix"), pa.string()), "/")
    return data.filter(pc.is_in(keys, value_set=wanted))


# --- writing --------------------------------------------------------------------------------------


def _write_atomic(arrow_table, target: Path) -> None:
    import pyarrow.parquet as pq

    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        pq.write_table(arrow_table, tmp, compression="zstd")
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_part(path: str | Path, detector_id: dict, rows: dict[ViewKey, Detection], rank: int = 0) -> Path:
    """Append one chunk of detections as a new part file (atomically)."""
    pdir = parts_dir(path)
    # Names sort by writing time within a rank, so merging (first copy of a view wins) is reproducible.
    name = f"r{rank:04d}-{time.time_ns():020d}-{uuid.uuid4().hex[:8]}.parquet"
    part = pdir / name
    _write_atomic(LandmarkTable(detector_id, dict(rows)).to_arrow(), part)
    return part


def compact(path: str | Path, detector_id: dict) -> int:
    """Merge the main file and all parts into the main file (rows sorted by view), then drop the parts.

    Done in Arrow (the rows never become Python objects); a view in several files keeps its first
    copy, main file first, then parts in name order — the rule reading follows. Returns the row count.
    Crashing between the rename and the deletions leaves duplicates, which reading ignores.
    """
    import numpy as np
    import pyarrow as pa

    path = Path(path)
    pending = _table_files(path)
    if pending == [path] or not pending:
        return 0 if not pending else _read_file(path)[1].num_rows
    pieces = []
    for file in pending:
        file_id, data = _read_file(file)
        if file_id != detector_id:
            raise DataError(file, "", "landmark table made by a different detector: "
                            + describe_id_difference(file_id, detector_id),
                            OTHER_TABLE_HINT)
        pieces.append(data.select(list(COLUMNS)).cast(table_schema(detector_id)))
    merged = pa.concat_tables(pieces)
    order = pa.array(np.arange(merged.num_rows))
    first = (merged.select(["scan", "viewpoint", "ix"]).append_column("row", order)
             .group_by(["scan", "viewpoint", "ix"]).aggregate([("row", "min")]))
    merged = merged.take(first.column("row_min")).sort_by([("scan", "ascending"),
                                                           ("viewpoint", "ascending"), ("ix", "ascending")])
    _write_atomic(merged.replace_schema_metadata(table_schema(detector_id).metadata), path)
    for part in pending:
        if part != path:
            part.unlink(missing_ok=True)
    pdir = parts_dir(path)
    if pdir.is_dir() and not any(pdir.iterdir()):
        pdir.rmdir()
    return merged.num_rows

