"""Reading R2R-format trajectory files into compact arrays, and checking them against the graphs.

A trajectory is one R2R path (``path_id``); its instructions ride along as a list. Files are read
in bounded chunks (:func:`read_chunks`): one block of lines at a time through Arrow's JSON reader
when the file holds one record per line, else one record at a time from a streaming JSON-array
reader; each chunk is resolved against the graphs on its own (:func:`resolve_chunk`), so memory does
not depend on the length of the file.

A record with a wrong shape (no scan, a path that is not a list of strings, a non-numeric heading)
means the file is wrong and raises :class:`DataError` with file and record. A well-formed record
the graphs cannot support is skipped with a named, counted reason (see ``SKIP_*``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from syfis.builder.world import GraphCatalog
from syfis.counts import Counts
from syfis.errors import DataError

SKIP_UNKNOWN_SCAN = "unknown_scan"
SKIP_UNKNOWN_VIEWPOINT = "unknown_viewpoint"
SKIP_SINGLE_VIEWPOINT = "path_of_length_1"
SKIP_NOT_A_CANDIDATE = "target_not_among_candidates"
SKIP_DUPLICATE_ID = "duplicate_traj_id"

_CHUNK = 1 << 22
CHUNK_RECORDS = 16_384  # records per chunk of the record-by-record reader
_NO_INSTRUCTIONS: list[str] = []  # shared by every record without instructions (never mutated)


def iter_json_array(path: Path) -> Iterator[object]:
    """The elements of a top-level JSON array, decoded one at a time."""
    decoder = json.JSONDecoder()
    consumed = 0  # characters dropped from the front of the buffer, for error positions
    try:
        f = path.open(encoding="utf-8")
    except OSError as e:
        raise DataError(
            path,
            "",
            f"cannot read trajectory file: {e.strerror}",
            "check the path given to --trajectories / --data-dir",
        ) from None
    with f:
        buf = f.read(_CHUNK)
        eof = len(buf) < _CHUNK
        pos = 0

        def fill() -> None:
            nonlocal buf, pos, eof, consumed
            more = f.read(_CHUNK)
            eof = len(more) < _CHUNK
            consumed += pos
            buf = buf[pos:] + more
            pos = 0

        def skip_ws() -> None:
            nonlocal pos
            while True:
                while pos < len(buf) and buf[pos] in " \t\r\n":
                    pos += 1
                if pos < len(buf) or eof:
                    return
                fill()

        def fail(reason: str) -> DataError:
            return DataError(
                path,
                f"character {consumed + pos}",
                reason,
                "the file is truncated or not an R2R-format JSON list; download or write it again",
            )

        skip_ws()
        if pos >= len(buf) or buf[pos] != "[":
            raise fail("expected a JSON list of trajectories ('[' ... ']')")
        pos += 1
        skip_ws()
        if pos < len(buf) and buf[pos] == "]":
            return
        while True:
            skip_ws()
            while True:
                try:
                    obj, end = decoder.raw_decode(buf, pos)
                    break
                except json.JSONDecodeError as e:
                    if eof:
                        raise fail(f"malformed JSON: {e.msg}") from None
                    fill()
            # A number or literal may continue past the buffer end; objects and lists cannot.
            if end >= len(buf) and not eof and not isinstance(obj, (dict, list)):
                fill()
                continue
            pos = end
            yield obj
            skip_ws()
            if pos >= len(buf):
                raise fail("the list is not closed with ']'")
            if buf[pos] == "]":
                return
            if buf[pos] != ",":
                raise fail(f"expected ',' or ']' between records, found {buf[pos]!r}")
            pos += 1


@dataclass
class Trajectories:
    """Trajectories as arrays. ``path`` holds viewpoint ids (interned, or graph gids once resolved)."""

    file: str
    traj_id: list[str]
    scan: list[str]
    heading: np.ndarray
    path_offsets: np.ndarray  # len = n + 1
    path: np.ndarray
    instructions: list[list[str]]
    names: list[str] = field(default_factory=list)  # interned viewpoint names (before resolving)
    edges: np.ndarray | None = (
        None  # once resolved: edge id of the move leaving each path position, −1 at the end
    )
    # Per id its value when it is a plain decimal integer (no sign, no leading zero, ≤ 18 digits:
    # R2R, PREVALENT, `syfis paths`), −1 when it is not; None = not computed, see ``numbers``.
    int_ids: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.traj_id)

    def lengths(self) -> np.ndarray:
        return np.diff(self.path_offsets)

    def numbers(self) -> np.ndarray | None:
        """:func:`numeric_ids` of ``traj_id`` (from ``int_ids`` when the reader kept them)."""
        if self.int_ids is None:
            return numeric_ids(self.traj_id)
        return self.int_ids if bool((self.int_ids >= 0).all()) else None

    def subset(self, order: np.ndarray) -> Trajectories:
        """The trajectories at ``order``, in that order."""
        order = np.asarray(order, dtype=np.int64)
        lens = self.lengths()[order]
        offsets = np.zeros(len(order) + 1, dtype=np.int64)
        np.cumsum(lens, out=offsets[1:])
        starts = self.path_offsets[order]
        flat = np.repeat(starts - offsets[:-1], lens) + np.arange(offsets[-1])
        return Trajectories(
            self.file,
            [self.traj_id[i] for i in order],
            [self.scan[i] for i in order] if self.scan else [],
            self.heading[order],
            offsets,
            self.path[flat],
            [self.instructions[i] for i in order],
            self.names,
            None if self.edges is None else self.edges[flat],
            None if self.int_ids is None else self.int_ids[order],
        )


def _bad(path: Path, i: int, path_id: object, reason: str) -> DataError:
    return DataError(
        path,
        f"record {i} (path_id {path_id})",
        reason,
        "each record needs scan (string), path_id, path (list of viewpoint ids) and "
        "heading (radians), as in R2R_train.json",
    )


class LayoutChanged(Exception):
    """The line reader met a block it cannot take after it had handed out chunks: start again with
    the record-by-record reader (``read_chunks(path, fast=False)``)."""


def read_chunks(path: str | Path, records: int | None = None, fast: bool = True) -> Iterator[Trajectories]:
    """An R2R-format file (R2R, R4R, PREVALENT augmentation, ``syfis paths`` output) in chunks.

    Files with one record per line (what ``syfis paths`` writes) are parsed block by block by Arrow's
    JSON reader; anything that path cannot take — other layouts, odd types, missing fields — goes
    through the record-by-record reader, which also names the record of any problem. When that is
    found only after the first chunks were handed out, :class:`LayoutChanged` is raised.
    Viewpoint names are interned per chunk (``Trajectories.names``).
    """
    path = Path(path)
    blocks = _line_blocks(path) if fast and path.is_file() else None
    if blocks is not None:
        handed_out = False
        for chunk in _line_chunks(blocks):
            if chunk is None:
                if handed_out:
                    raise LayoutChanged(str(path))
                break
            handed_out = True
            yield chunk
        else:
            if handed_out:
                return
    yield from _record_chunks(path, records or CHUNK_RECORDS)


_FAST_BLOCK = 1 << 24


def _drop_record_commas(chunk: bytes) -> bytes:
    """Blank the comma of every ``},<newline>`` so the lines become NDJSON (``bytes.replace``: C speed).

    A JSON string cannot hold a raw newline, so ``},`` before one is always between records or,
    in another layout, inside a record — which then fails to parse and takes the slow path.
    """
    chunk = chunk.replace(b"},\n", b"} \n")
    return chunk.replace(b"},\r", b"} \r") if b"\r" in chunk else chunk


def _line_blocks(path: Path) -> Iterator[bytes] | None:
    """Blocks of a ``[`` / one record per line / ``]`` file as NDJSON; None for other layouts."""
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(1 << 20)
        f.seek(max(0, size - 4096))
        tail = f.read()
    body = head.lstrip()
    if not body.startswith(b"[") or body[1:].lstrip()[:1] != b"{" or head.count(b"\n") < 2:
        return None
    stripped = tail.rstrip()
    if not stripped.endswith(b"]"):
        return None
    start_at = head.index(b"[") + 1
    close_at = size - (len(tail) - len(stripped)) - 1  # offset of the closing bracket

    def blocks() -> Iterator[bytes]:
        with path.open("rb") as f:
            f.seek(start_at)
            pos, rest = start_at, b""
            while pos < close_at:
                data = f.read(min(_FAST_BLOCK, close_at - pos))
                pos += len(data)
                chunk = rest + data
                if pos < close_at:
                    cut = chunk.rfind(b"\n") + 1
                    chunk, rest = chunk[:cut], chunk[cut:]
                yield _drop_record_commas(chunk)

    return blocks()


def _line_chunks(blocks: Iterator[bytes]) -> Iterator[Trajectories | None]:
    """One chunk per block of lines; None (and stop) at a block the Arrow reader cannot take."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.json as pj

    schema = pa.schema(
        [
            ("scan", pa.string()),
            ("path", pa.list_(pa.string())),
            ("heading", pa.float64()),
            ("instructions", pa.list_(pa.string())),
        ]
    )
    options = pj.ParseOptions(explicit_schema=schema, unexpected_field_behavior="infer")
    for block in blocks:
        if not block or block.isspace():  # isspace stops at the first record; strip() would copy
            continue
        try:
            chunk = _line_chunk(pa, pc, pj, block, options)
        except (pa.ArrowInvalid, ValueError):
            chunk = None
        finally:
            pa.default_memory_pool().release_unused()
        yield chunk
        if chunk is None:
            return


def _line_chunk(pa, pc, pj, block: bytes, options) -> Trajectories | None:
    t = pj.read_json(
        pa.py_buffer(block),
        parse_options=options,
        read_options=pj.ReadOptions(block_size=max(1 << 20, len(block) // 4 + 1)),
    )
    ids = t.column("path_id") if "path_id" in t.column_names else None
    if ids is None or not (pa.types.is_integer(ids.type) or pa.types.is_string(ids.type)):
        return None
    scan, vps, heading = t.column("scan"), t.column("path"), t.column("heading")
    if any(c.null_count for c in (ids, scan, vps, heading)):
        return None
    n_vps = pc.list_value_length(vps).to_numpy()
    h = heading.to_numpy()
    if (n_vps == 0).any() or not np.isfinite(h).all() or (pc.utf8_length(scan).to_numpy() == 0).any():
        return None
    values = pc.list_flatten(vps).combine_chunks().dictionary_encode()
    if values.null_count:
        return None
    traj_ids = pc.cast(ids, pa.string()).to_pylist()
    if pa.types.is_integer(ids.type):
        numbers = ids.to_numpy().astype(np.int64)
        numbers[(numbers < 0) | (numbers >= 10**18)] = -1  # only plain decimal text may skip the text
    else:
        numbers = plain_numbers(traj_ids)
    codes = scan.combine_chunks().dictionary_encode()
    names = np.array(codes.dictionary.to_pylist(), dtype=object)
    instr = t.column("instructions")
    counts = pc.list_value_length(instr).to_numpy(zero_copy_only=False)
    if (counts > 0).any():
        instructions = [x if x else _NO_INSTRUCTIONS for x in instr.to_pylist()]
    else:
        instructions = [_NO_INSTRUCTIONS] * len(t)
    offsets = np.zeros(len(n_vps) + 1, dtype=np.int64)
    np.cumsum(n_vps, out=offsets[1:])
    return Trajectories(
        "",
        traj_ids,
        names[codes.indices.to_numpy()].tolist(),
        h.astype(np.float64),
        offsets,
        values.indices.to_numpy().astype(np.int32),
        instructions,
        values.dictionary.to_pylist(),
        int_ids=numbers,
    )


def _record_chunks(path: Path, records: int) -> Iterator[Trajectories]:
    """The record-by-record reader, ``records`` trajectories per chunk; errors name the record."""
    batch: list[tuple[str, str, float, list[str], list[str]]] = []
    for i, rec in enumerate(iter_json_array(path)):
        if not isinstance(rec, dict):
            raise _bad(path, i, None, "record is not an object")
        path_id = rec.get("path_id", rec.get("id"))
        if path_id is None or isinstance(path_id, (dict, list)):
            raise _bad(path, i, path_id, "missing or non-scalar 'path_id'")
        scan = rec.get("scan")
        if not isinstance(scan, str) or not scan:
            raise _bad(path, i, path_id, "missing or non-string 'scan'")
        vps = rec.get("path")
        if not isinstance(vps, list) or not vps or not all(isinstance(v, str) for v in vps):
            raise _bad(path, i, path_id, "'path' must be a non-empty list of viewpoint ids")
        heading = rec.get("heading")
        if isinstance(heading, bool) or not isinstance(heading, (int, float)) or not math.isfinite(heading):
            raise _bad(path, i, path_id, "'heading' must be a finite number (radians)")
        instr = rec.get("instructions", [])
        if not isinstance(instr, list) or not all(isinstance(s, str) for s in instr):
            raise _bad(path, i, path_id, "'instructions' must be a list of strings")
        batch.append((str(path_id), scan, float(heading), vps, instr if instr else _NO_INSTRUCTIONS))
        if len(batch) == records:
            yield _chunk_of_records(batch)
            batch = []
    if batch:
        yield _chunk_of_records(batch)


def _chunk_of_records(batch: list[tuple[str, str, float, list[str], list[str]]]) -> Trajectories:
    intern: dict[str, int] = {}
    flat = [intern.setdefault(v, len(intern)) for rec in batch for v in rec[3]]
    offsets = np.zeros(len(batch) + 1, dtype=np.int64)
    np.cumsum(np.array([len(rec[3]) for rec in batch], dtype=np.int64), out=offsets[1:])
    traj_ids = [rec[0] for rec in batch]
    return Trajectories(
        "",
        traj_ids,
        [rec[1] for rec in batch],
        np.array([rec[2] for rec in batch], dtype=np.float64),
        offsets,
        np.array(flat, dtype=np.int32),
        [rec[4] for rec in batch],
        list(intern),
        int_ids=plain_numbers(traj_ids),
    )


def plain_numbers(traj_ids: list[str]) -> np.ndarray:
    """Per id its value when it is a plain decimal integer (as :func:`numeric_ids` accepts), else −1."""
    if not traj_ids:
        return np.zeros(0, dtype=np.int64)
    ids = np.array(traj_ids, dtype=np.str_)
    lengths = np.char.str_len(ids)
    plain = np.char.isdigit(ids) & (lengths <= 18) & ((lengths == 1) | ~np.char.startswith(ids, "0"))
    out = np.full(len(traj_ids), -1, dtype=np.int64)
    out[plain] = ids[plain].astype(np.int64)
    return out


def numeric_ids(traj_ids: list[str]) -> np.ndarray | None:
    """The ids as int64 when every one is a plain decimal integer (no sign, no leading zero), else None."""
    if not traj_ids:
        return np.zeros(0, dtype=np.int64)
    ids = np.array(traj_ids, dtype=np.str_)
    lengths = np.char.str_len(ids)
    plain = np.char.isdigit(ids) & (lengths <= 18) & ((lengths == 1) | ~np.char.startswith(ids, "0"))
    return ids.astype(np.int64) if plain.all() else None


def natural_order(traj_ids: list[str]) -> np.ndarray:
    """Sort order of trajectory ids: numeric ids by value, then the others as strings."""
    ints = numeric_ids(traj_ids)
    if ints is not None:
        return np.argsort(ints, kind="stable")
    return np.array(
        sorted(
            range(len(traj_ids)),
            key=lambda i: (0, int(traj_ids[i]), "") if traj_ids[i].isdigit() else (1, 0, traj_ids[i]),
        ),
        dtype=np.int64,
    )


class SeenIds:
    """The trajectory ids met so far, to skip repeats (the first record with an id is kept).

    Plain decimal ids are kept as sorted int64 runs merged like a log-structured tree (8 bytes per
    id, amortised O(log n) per lookup); other ids (rare: R2R-format files use integers) as a set.
    For plain ids, equal values mean equal text, so this is equality of the ids as text.
    """

    def __init__(self) -> None:
        self.runs: list[np.ndarray] = []
        self.texts: set[str] = set()
        self.largest = -1  # of the plain ids met so far: a chunk of larger ids needs no lookup

    def repeated(self, traj_ids: list[str], numbers: np.ndarray) -> np.ndarray:
        """Per id (in file order) whether it was met before, earlier in this call included; records them."""
        dup = np.zeros(len(traj_ids), dtype=bool)
        at = np.flatnonzero(numbers >= 0)
        values = numbers[at]
        order = np.argsort(values, kind="stable")
        ranked = values[order]
        seen = np.zeros(len(values), dtype=bool)
        seen[order[1:]] = ranked[1:] == ranked[:-1]
        if len(values) and ranked[0] <= self.largest:
            for run in self.runs:
                pos = np.minimum(np.searchsorted(run, values), len(run) - 1)
                seen |= run[pos] == values
        dup[at] = seen
        new = np.sort(values[~seen])  # distinct: repeats inside the chunk are marked seen
        if len(new):
            self.largest = max(self.largest, int(new[-1]))
            self.runs.append(new)
            while len(self.runs) > 1 and len(self.runs[-2]) <= 2 * len(self.runs[-1]):
                last = self.runs.pop()  # runs hold disjoint ids: merging is a sort of two sorted runs
                self.runs[-1] = np.sort(np.concatenate([self.runs[-1], last]), kind="stable")
        for i in np.flatnonzero(numbers < 0).tolist():
            t = traj_ids[i]
            if t in self.texts:
                dup[i] = True
            else:
                self.texts.add(t)
        return dup


_MOVES_PER_PASS = 1 << 21


def _distinct(values: np.ndarray, space: int) -> tuple[np.ndarray, np.ndarray]:
    """The distinct values (ascending) of non-negative ``values`` < ``space`` and each one's position
    among them: a marking pass over the dense space (np.unique hashes, which costs seconds here)."""
    if space > 1 << 26:  # a sparse space: sort instead
        distinct, inverse = np.unique(values, return_inverse=True)
        return distinct, inverse.reshape(-1)
    used = np.zeros(space, dtype=bool)
    used[values] = True
    remap = np.cumsum(used, dtype=np.int64) - 1
    return np.flatnonzero(used), remap[values]


def resolve_chunk(trajs: Trajectories, catalog: GraphCatalog, seen: SeenIds, skipped: Counts) -> Trajectories:
    """The trajectories of a chunk the graphs support (file order), paths and edges as ids of the
    catalog's running index; what they cannot support is counted in ``skipped`` with a reason.

    The reasons are checked in a fixed order (repeated id, scan, viewpoints, length, moves) and a
    trajectory counts under the first that applies. Works on whole columns (int32, bounded passes).
    """
    n = len(trajs)
    keep = np.ones(n, dtype=bool)

    def skip(i: int, reason: str, detail: str) -> None:
        keep[i] = False
        skipped.add(reason, example=f"path_id {trajs.traj_id[i]}: {detail}")

    numbers = trajs.int_ids if trajs.int_ids is not None else plain_numbers(trajs.traj_id)
    for i in np.flatnonzero(seen.repeated(trajs.traj_id, numbers)):
        skip(int(i), SKIP_DUPLICATE_ID, "the id appears earlier in the file; the first one is kept")
    scan_names = sorted(set(trajs.scan))
    catalog.add(scan_names)
    index = catalog.running()
    scan_row = {s: r for r, s in enumerate(scan_names)}
    traj_scan = np.fromiter((scan_row[s] for s in trajs.scan), dtype=np.int32, count=n)
    unknown_scan = np.array([s not in index.graphs for s in scan_names], dtype=bool)
    for i in np.flatnonzero(keep & unknown_scan[traj_scan]):
        skip(int(i), SKIP_UNKNOWN_SCAN, f"scan {trajs.scan[i]!r} has no connectivity file")
    # Interned viewpoint -> gid, per scan (a viewpoint id is only meaningful inside its scan): one
    # lookup per distinct (scan, name) pair of the chunk.
    lengths = trajs.lengths()
    width = max(1, len(trajs.names))
    pairs, inverse = _distinct(np.repeat(traj_scan.astype(np.int64), lengths) * width + trajs.path,
                               len(scan_names) * width)
    pair_gid = np.full(len(pairs), -1, dtype=np.int32)
    for u, pair in enumerate(pairs.tolist()):
        row, k = divmod(pair, width)
        graph = index.graphs.get(scan_names[row])
        if graph is None:
            continue
        name = trajs.names[k]
        j = graph.index.get(name)
        if j is not None and name in graph:
            pair_gid[u] = index.scan_offset[scan_names[row]] + j
    gid_path = pair_gid[inverse]
    unknown = np.add.reduceat((gid_path < 0).astype(np.int32), trajs.path_offsets[:-1]) if n else np.zeros(0)
    for i in np.flatnonzero(keep & (unknown > 0)):
        a, b = trajs.path_offsets[i], trajs.path_offsets[i + 1]
        bad = trajs.names[trajs.path[a + int(np.argmax(gid_path[a:b] < 0))]]
        skip(
            int(i), SKIP_UNKNOWN_VIEWPOINT, f"viewpoint {bad} is not an included viewpoint of {trajs.scan[i]}"
        )
    for i in np.flatnonzero(keep & (lengths == 1)):
        skip(int(i), SKIP_SINGLE_VIEWPOINT, "a single viewpoint has no move to describe")
    # Every move must go to a candidate of its viewpoint; the edge of each move is kept for later stages.
    is_move = np.ones(len(gid_path), dtype=bool)
    is_move[trajs.path_offsets[1:] - 1] = False
    is_move &= np.repeat(keep, lengths)
    edge_at = np.full(len(gid_path), -1, dtype=np.int32)
    owner_of = np.repeat(np.arange(n, dtype=np.int32), lengths)
    for lo in range(0, len(gid_path), _MOVES_PER_PASS):
        pos = lo + np.flatnonzero(is_move[lo : lo + _MOVES_PER_PASS])
        edges = index.edge_of(gid_path[pos], gid_path[pos + 1])
        edge_at[pos] = edges
        for p in pos[edges < 0]:
            i = int(owner_of[p])
            if keep[i]:
                skip(
                    i,
                    SKIP_NOT_A_CANDIDATE,
                    f"{trajs.names[trajs.path[p + 1]]} is not a candidate of {trajs.names[trajs.path[p]]}",
                )
    resolved = Trajectories(
        trajs.file,
        trajs.traj_id,
        trajs.scan,
        trajs.heading,
        trajs.path_offsets,
        gid_path,
        trajs.instructions,
        edges=edge_at,
        int_ids=numbers,
    )
    return resolved if keep.all() else resolved.subset(np.flatnonzero(keep))
