"""Reading R2R-format trajectory files into compact arrays, and checking them against the graphs.

A trajectory is one R2R path (``path_id``); its instructions ride along as a list. Files are
parsed one record at a time from a streaming JSON-array reader and viewpoint ids are interned, so a
million-path augmentation file costs tens of MB rather than the GBs of ``json.load``.

A record with a wrong shape (no scan, a path that is not a list of strings, a non-numeric heading)
means the file is wrong and raises :class:`DataError` with file and record. A well-formed record
the graphs cannot support is skipped with a named, counted reason (see ``SKIP_*``).
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from syfis.builder.world import GraphIndex
from syfis.errors import DataError
from syfis.graph import GraphStore

SKIP_UNKNOWN_SCAN = "unknown_scan"
SKIP_UNKNOWN_VIEWPOINT = "unknown_viewpoint"
SKIP_SINGLE_VIEWPOINT = "path_of_length_1"
SKIP_NOT_A_CANDIDATE = "target_not_among_candidates"
SKIP_DUPLICATE_ID = "duplicate_traj_id"

_CHUNK = 1 << 22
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
    # The ids as int64 when the file stored them as plain non-negative integers (R2R, PREVALENT,
    # `syfis paths`): saves re-parsing a million id strings. None = not known, see ``numbers``.
    int_ids: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.traj_id)

    def lengths(self) -> np.ndarray:
        return np.diff(self.path_offsets)

    def numbers(self) -> np.ndarray | None:
        """:func:`numeric_ids` of ``traj_id`` (from ``int_ids`` when the reader kept them)."""
        return self.int_ids if self.int_ids is not None else numeric_ids(self.traj_id)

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
            [self.scan[i] for i in order],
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


def read_trajectories(path: str | Path) -> Trajectories:
    """Read an R2R-format file (R2R, R4R, PREVALENT augmentation, ``syfis paths`` output).

    Files with one record per line (what ``syfis paths`` writes) are parsed by Arrow's JSON reader;
    anything that path cannot take — other layouts, odd types, missing fields — goes through the
    record-by-record reader, which also names the record of any problem.
    """
    path = Path(path)
    fast = _read_line_records(path)
    return fast if fast is not None else _read_records(path)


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


def _intern(names, known):
    """Ids of a block's distinct viewpoint ``names`` in the ``known`` names, appending new ones
    (first-seen order, as a dict's ``setdefault`` would) — one hash lookup per name, in Arrow."""
    import pyarrow as pa
    import pyarrow.compute as pc

    ids = pc.index_in(names, value_set=known).fill_null(-1).to_numpy(zero_copy_only=False).astype(np.int32)
    new = np.flatnonzero(ids < 0)
    ids[new] = len(known) + np.arange(len(new), dtype=np.int32)
    if len(new):
        known = pa.concat_arrays([known, names.take(pa.array(new))])
    return ids, known


def _read_line_records(path: Path) -> Trajectories | None:
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.json as pj

    if not path.is_file():
        return None
    blocks = _line_blocks(path)
    if blocks is None:
        return None
    schema = pa.schema(
        [
            ("scan", pa.string()),
            ("path", pa.list_(pa.string())),
            ("heading", pa.float64()),
            ("instructions", pa.list_(pa.string())),
        ]
    )
    options = pj.ParseOptions(explicit_schema=schema, unexpected_field_behavior="infer")
    known = pa.array([], pa.string())  # interned viewpoint names, id = position
    scan_names: dict[str, str] = {}
    traj_ids: list[str] = []
    scans: list[str] = []
    headings, lengths, flat, int_ids = [], [], [], []
    instructions: list[list[str]] = []
    try:
        for block in blocks:
            if not block or block.isspace():  # isspace stops at the first record; strip() would copy
                continue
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
            lut, known = _intern(values.dictionary, known)
            flat.append(lut[values.indices.to_numpy()])
            lengths.append(n_vps)
            headings.append(h)
            traj_ids.extend(pc.cast(ids, pa.string()).to_pylist())
            if int_ids is not None and pa.types.is_integer(ids.type):
                int_ids.append(ids.to_numpy().astype(np.int64))
            else:
                int_ids = None
            codes = scan.combine_chunks().dictionary_encode()
            names = [scan_names.setdefault(x, x) for x in codes.dictionary.to_pylist()]
            names = np.array(names, dtype=object)
            scans.extend(names[codes.indices.to_numpy()].tolist())
            instr = t.column("instructions")
            counts = pc.list_value_length(instr).to_numpy(zero_copy_only=False)
            if (counts > 0).any():
                instructions.extend(x if x else _NO_INSTRUCTIONS for x in instr.to_pylist())
            else:
                instructions.extend([_NO_INSTRUCTIONS] * len(t))
    except (pa.ArrowInvalid, ValueError):
        return None
    finally:
        pa.default_memory_pool().release_unused()
    if not lengths:
        return None
    all_lengths = np.concatenate(lengths)
    offsets = np.zeros(len(all_lengths) + 1, dtype=np.int64)
    np.cumsum(all_lengths, out=offsets[1:])
    numbers = None
    if int_ids is not None:
        numbers = np.concatenate(int_ids)
        # Only ids whose decimal text is plain (what numeric_ids accepts) may skip the text.
        if not ((numbers >= 0) & (numbers < 10**18)).all():
            numbers = None
    return Trajectories(
        str(path),
        traj_ids,
        scans,
        np.concatenate(headings),
        offsets,
        np.concatenate(flat),
        instructions,
        known.to_pylist(),
        int_ids=numbers,
    )


def _read_records(path: Path) -> Trajectories:
    intern: dict[str, int] = {}
    scan_names: dict[str, str] = {}
    traj_ids: list[str] = []
    scans: list[str] = []
    headings: list[float] = []
    lengths: list[int] = []
    flat: list[int] = []
    instructions: list[list[str]] = []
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
        traj_ids.append(str(path_id))
        scans.append(scan_names.setdefault(scan, scan))
        headings.append(float(heading))
        lengths.append(len(vps))
        for v in vps:
            k = intern.get(v)
            if k is None:
                k = intern[v] = len(intern)
            flat.append(k)
        instructions.append(instr if instr else _NO_INSTRUCTIONS)
    offsets = np.zeros(len(lengths) + 1, dtype=np.int64)
    np.cumsum(np.array(lengths, dtype=np.int64), out=offsets[1:])
    return Trajectories(
        str(path),
        traj_ids,
        scans,
        np.array(headings, dtype=np.float64),
        offsets,
        np.array(flat, dtype=np.int32),
        instructions,
        list(intern),
    )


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


@dataclass
class Resolved:
    """Trajectories that the graphs support (sorted by id, paths as graph gids) and the skips."""

    trajectories: Trajectories
    index: GraphIndex
    skipped: Counter
    examples: dict[str, str]


_MOVES_PER_PASS = 1 << 21


def resolve(trajs: Trajectories, store: GraphStore) -> Resolved:
    """Map viewpoints to graph ids and skip, with a counted reason, what the graphs cannot support.

    Works on whole columns (int32, in bounded passes) so a million trajectories stay within a few
    hundred MB.
    """
    skipped: Counter = Counter()
    examples: dict[str, str] = {}
    n = len(trajs)
    keep = np.ones(n, dtype=bool)

    def skip(i: int, reason: str, detail: str) -> None:
        keep[i] = False
        skipped[reason] += 1
        examples.setdefault(reason, f"path_id {trajs.traj_id[i]}: {detail}")

    ints = trajs.numbers()
    if ints is not None:
        by_id = np.argsort(ints, kind="stable")
        repeat = np.flatnonzero(ints[by_id][1:] == ints[by_id][:-1]) + 1
        dups = np.sort(by_id[repeat])
    else:
        seen: set[str] = set()
        dups = []
        for i, t in enumerate(trajs.traj_id):
            if t in seen:
                dups.append(i)
            seen.add(t)
    for i in dups:
        skip(int(i), SKIP_DUPLICATE_ID, "the id appears earlier in the file; the first one is kept")
    scan_names = sorted(set(trajs.scan))
    known = [s for s in scan_names if s in store]
    index = GraphIndex.load(store, known)
    # Interned viewpoint -> gid, per scan (a viewpoint id is only meaningful inside its scan).
    lut = np.full((len(scan_names), len(trajs.names)), -1, dtype=np.int32)
    for row, scan in enumerate(scan_names):
        if scan not in index.graphs:
            continue
        graph, off = index.graphs[scan], index.scan_offset[scan]
        for k, name in enumerate(trajs.names):
            j = graph.index.get(name)
            if j is not None and name in graph:
                lut[row, k] = off + j
    scan_row = {s: r for r, s in enumerate(scan_names)}
    traj_scan = np.fromiter((scan_row[s] for s in trajs.scan), dtype=np.int32, count=n)
    for i in np.flatnonzero(
        keep & np.isin(traj_scan, [scan_row[s] for s in scan_names if s not in index.graphs])
    ):
        skip(int(i), SKIP_UNKNOWN_SCAN, f"scan {trajs.scan[i]!r} has no connectivity file")
    lengths = trajs.lengths()
    gid_path = lut[np.repeat(traj_scan, lengths), trajs.path]
    del lut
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
    del is_move, owner_of
    resolved = Trajectories(
        trajs.file,
        trajs.traj_id,
        trajs.scan,
        trajs.heading,
        trajs.path_offsets,
        gid_path,
        trajs.instructions,
        edges=edge_at,
        int_ids=ints,
    )
    kept = np.flatnonzero(keep)
    if ints is not None:
        order = kept[np.argsort(ints[kept], kind="stable")]
    else:
        order = kept[natural_order([trajs.traj_id[i] for i in kept])]
    if len(order) == n and (order == np.arange(n)).all():
        return Resolved(resolved, index, skipped, examples)
    return Resolved(resolved.subset(order), index, skipped, examples)
