"""Reading R2R-format trajectory files into compact arrays (:class:`Trajectories`).

A trajectory is one R2R path (``path_id``); its instructions ride along as a list. Files are read
in bounded chunks (:func:`read_chunks`): one block of lines at a time through Arrow's JSON reader
when the file holds one record per line, else one record at a time from a streaming JSON-array
reader; each chunk is resolved against the graphs on its own (:func:`.resolve.resolve_chunk`), so
memory does not depend on the length of the file.

A record with a wrong shape (no scan, a path that is not a list of strings, a non-numeric heading)
means the file is wrong and raises :class:`DataError` with file and record; checking records against
the graphs is :mod:`.resolve`'s job, and the ids' numbers and order :mod:`.ids`'.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from syfis.builder.ids import numeric_ids, plain_numbers
from syfis.errors import DataError
from syfis.io.jsonio import Utf8Reader

_CHUNK = 1 << 22
CHUNK_RECORDS = 16_384  # records per chunk of the record-by-record reader
_NO_INSTRUCTIONS: list[str] = []  # shared by every record without instructions (never mutated)


def iter_json_array(path: Path) -> Iterator[object]:
    """The elements of a top-level JSON array, decoded one at a time."""
    decoder = json.JSONDecoder()
    consumed = 0  # characters dropped from the front of the buffer, for error positions
    try:
        raw = path.open("rb")
    except OSError as e:
        raise DataError(
            path,
            "",
            f"cannot read trajectory file: {e.strerror}",
            "check the path given to --trajectories / --data-dir",
        ) from None
    with raw:
        f = Utf8Reader(raw, path)  # as read_json decodes: a BOM accepted, a byte that is not UTF-8 named
        buf = f.read(_CHUNK)
        eof = f.eof
        pos = 0

        def fill() -> None:
            nonlocal buf, pos, eof, consumed
            more = f.read(_CHUNK)
            eof = f.eof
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
    """Trajectories as arrays. ``path`` holds viewpoint ids (interned, or graph gids once resolved).

    Scans are codes into ``scans`` (a chunk holds a few dozen scans and a million trajectories: no
    string per trajectory). ``traj_id`` and ``instructions`` are Python lists as the record-by-record
    reader makes them, or Arrow arrays (``string``, ``list<string>``) as the line reader and the spill
    give them, where they only travel on to the output columns (:meth:`ids`, :meth:`id_at` read them).
    """

    file: str
    traj_id: list[str] | pa.Array
    scan_code: np.ndarray  # int32 per trajectory, into ``scans``
    scans: list[str]
    heading: np.ndarray
    path_offsets: np.ndarray  # len = n + 1
    path: np.ndarray
    instructions: list[list[str]] | pa.Array
    names: list[str] = field(default_factory=list)  # interned viewpoint names (before resolving)
    edges: np.ndarray | None = (
        None  # once resolved: edge id of the move leaving each path position, −1 at the end
    )
    # Per id its value when it is a plain decimal integer (no sign, no leading zero, ≤ 18 digits:
    # R2R, PREVALENT, `syfis paths`), −1 when it is not; None = not computed, see ``numbers``.
    int_ids: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.traj_id)

    @property
    def scan(self) -> list[str]:
        """The scan of each trajectory (a list built on demand: prefer ``scan_code``)."""
        return [self.scans[c] for c in self.scan_code.tolist()]

    def ids(self) -> list[str]:
        """``traj_id`` as a list of strings."""
        return self.traj_id if isinstance(self.traj_id, list) else self.traj_id.to_pylist()

    def id_at(self, i: int) -> str:
        """The id of trajectory ``i`` as a string."""
        value = self.traj_id[i]
        return value if isinstance(value, str) else value.as_py()

    def lengths(self) -> np.ndarray:
        return np.diff(self.path_offsets)

    def numbers(self) -> np.ndarray | None:
        """:func:`numeric_ids` of ``traj_id`` (from ``int_ids`` when the reader kept them)."""
        if self.int_ids is None:
            return numeric_ids(self.ids())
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
            _take(self.traj_id, order),
            self.scan_code[order],
            self.scans,
            self.heading[order],
            offsets,
            self.path[flat],
            _take(self.instructions, order),
            self.names,
            None if self.edges is None else self.edges[flat],
            None if self.int_ids is None else self.int_ids[order],
        )


def _take(values: list | pa.Array, order: np.ndarray) -> list | pa.Array:
    if isinstance(values, list):
        return [values[i] for i in order.tolist()]
    return values.take(pa.array(order))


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


def read_chunks(path: str | Path, records: int | None = None, fast: bool = True,
                threads: int = 1) -> Iterator[Trajectories]:
    """An R2R-format file (R2R, R4R, PREVALENT augmentation, ``syfis paths`` output) in chunks.

    Files with one record per line (what ``syfis paths`` writes) are parsed block by block by Arrow's
    JSON reader, ``threads`` blocks at a time (the parser releases the GIL, so the caller's work on a
    chunk overlaps the parsing of the next ones; chunks still come in file order). Anything that path
    cannot take — other layouts, odd types, missing fields — goes through the record-by-record reader,
    which also names the record of any problem. When that is found only after the first chunks were
    handed out, :class:`LayoutChanged` is raised. Viewpoint names are interned per chunk
    (``Trajectories.names``).
    """
    path = Path(path)
    blocks = _line_blocks(path) if fast and path.is_file() else None
    if blocks is not None:
        handed_out = False
        for chunk in _line_chunks(blocks, threads):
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


# 8 MB blocks of lines (~24k records): the reading pass of 1.07M paths peaks at ~280 MiB against
# ~380 MiB with 16 MB blocks (each parsing thread holds a block and its table), at the same speed.
_FAST_BLOCK = 1 << 23
# Parsing threads are capped: each holds a block and its parsed table (~25 MB), and beyond a few the
# thread that resolves the chunks is the bottleneck anyway.
MAX_THREADS = 4
_CUT_PROBE = 1 << 16  # bytes read past a block's nominal end to find the line end it is cut at


def _drop_record_commas(chunk: bytearray) -> bytearray:
    """Blank, in place, the comma of every ``},<newline>`` so the lines become NDJSON.

    A JSON string cannot hold a raw newline, so ``},`` before one is always between records or,
    in another layout, inside a record — which then fails to parse and takes the slow path. numpy
    passes (not ``bytes.replace``), so the parsing threads do it without holding the GIL.
    """
    a = np.frombuffer(chunk, dtype=np.uint8)
    last = np.flatnonzero(a == ord("\n")) - 1  # the last character of each line …
    last = np.where((last >= 0) & (a[np.maximum(last, 0)] == ord("\r")), last - 1, last)  # … before "\r\n"
    comma = (last >= 1) & (a[np.maximum(last, 0)] == ord(",")) & (a[np.maximum(last - 1, 0)] == ord("}"))
    a[last[comma]] = ord(" ")
    return chunk


def _line_blocks(path: Path) -> Iterator[bytearray] | None:
    """Blocks of whole lines of a ``[`` / one record per line / ``]`` file (the record commas still
    in: :func:`_drop_record_commas` is the parser's job); None for other layouts."""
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

    def blocks() -> Iterator[bytearray]:
        # A block ends at the first newline from its nominal end on, found by probing forward, so that
        # every block is one read of exactly its bytes (no concatenation of a remainder).
        with path.open("rb") as f:
            pos = start_at
            while pos < close_at:
                end = min(close_at, pos + _FAST_BLOCK)
                f.seek(end)
                while end < close_at:
                    probe = f.read(min(_CUT_PROBE, close_at - end))
                    cut = probe.find(b"\n")
                    if cut >= 0:
                        end += cut + 1
                        break
                    end += len(probe)  # a line longer than the probe: read on
                f.seek(pos)
                block = bytearray(end - pos)  # writable: the parser blanks the record commas in place
                f.readinto(block)
                yield block
                pos = end

    return blocks()


def _ordered(fn, items: Iterator, threads: int) -> Iterator:
    """``map(fn, items)`` in order, ``threads`` (at most :data:`MAX_THREADS`) calls at a time in a thread
    pool (``threads`` ≤ 1: in this thread). At most ``threads`` + 1 items are in flight, so memory stays
    bounded."""
    threads = min(threads, MAX_THREADS)
    if threads <= 1:
        yield from map(fn, items)
        return
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(threads, thread_name_prefix="syfis-read") as pool:
        pending: deque = deque()
        try:
            for item in items:
                pending.append(pool.submit(fn, item))
                if len(pending) > threads:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        finally:  # the consumer stopped early: drop what was not started
            for future in pending:
                future.cancel()


def _line_chunks(blocks: Iterator[bytearray], threads: int = 1) -> Iterator[Trajectories | None]:
    """One chunk per block of lines; None (and stop) at a block the Arrow reader cannot take."""
    import pyarrow.compute as pc
    import pyarrow.json as pj

    fields = [
        ("scan", pa.string()),
        ("path", pa.list_(pa.string())),
        ("heading", pa.float64()),
        ("instructions", pa.list_(pa.string())),
    ]
    # Other fields (``distance``, …) are skipped unparsed; ``path_id`` is an integer in R2R-format files,
    # and a string is tried when it is not.
    options = [pj.ParseOptions(explicit_schema=pa.schema([*fields, ("path_id", id_type)]),
                               unexpected_field_behavior="ignore") for id_type in (pa.int64(), pa.string())]

    def parse(block: bytearray) -> Trajectories | None:
        if not _is_utf8(block):  # Arrow would take it: the record reader names the byte instead
            return None
        block = _drop_record_commas(block)
        try:
            for option in options:
                try:
                    return _line_chunk(pa, pc, pj, block, option)
                except (pa.ArrowInvalid, ValueError):
                    continue
            return None
        finally:
            pa.default_memory_pool().release_unused()

    wanted = (b for b in blocks if b and not b.isspace())  # isspace stops at the first record
    for chunk in _ordered(parse, wanted, threads):
        yield chunk
        if chunk is None:
            return


def _is_utf8(block: bytearray) -> bool:
    """Whether ``block`` is UTF-8 text; an ASCII block (R2R's are) is told by one numpy pass."""
    if not block or int(np.frombuffer(block, dtype=np.uint8).max()) < 0x80:
        return True
    try:
        block.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return True


def _line_chunk(pa, pc, pj, block: bytearray, options) -> Trajectories | None:
    t = pj.read_json(
        pa.py_buffer(block),
        parse_options=options,
        # One thread per block: blocks are parsed side by side (Arrow's own threads do not overlap here).
        read_options=pj.ReadOptions(use_threads=False, block_size=max(1 << 20, len(block) // 4 + 1)),
    )
    ids, scan, vps, heading = t.column("path_id"), t.column("scan"), t.column("path"), t.column("heading")
    if any(c.null_count for c in (ids, scan, vps, heading)):
        return None
    n_vps = pc.list_value_length(vps).to_numpy()
    h = heading.to_numpy()
    if (n_vps == 0).any() or not np.isfinite(h).all() or (pc.utf8_length(scan).to_numpy() == 0).any():
        return None
    values = pc.list_flatten(vps).combine_chunks().dictionary_encode()
    if values.null_count:
        return None
    # Ids and instructions stay Arrow arrays: they only travel on, to the spill and the output columns.
    traj_ids = pc.cast(ids, pa.string()).combine_chunks()
    if pa.types.is_integer(ids.type):
        numbers = ids.to_numpy().astype(np.int64)
        numbers[(numbers < 0) | (numbers >= 10**18)] = -1  # only plain decimal text may skip the text
    else:
        numbers = plain_numbers(traj_ids.to_pylist())
    codes = scan.combine_chunks().dictionary_encode()
    instructions = t.column("instructions").combine_chunks()
    if instructions.null_count:  # a record without instructions has none
        instructions = pc.fill_null(instructions, pa.scalar([], instructions.type))
    offsets = np.zeros(len(n_vps) + 1, dtype=np.int64)
    np.cumsum(n_vps, out=offsets[1:])
    return Trajectories(
        "",
        traj_ids,
        codes.indices.to_numpy().astype(np.int32),
        codes.dictionary.to_pylist(),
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
    scans: dict[str, int] = {}
    scan_code = np.fromiter((scans.setdefault(rec[1], len(scans)) for rec in batch), dtype=np.int32,
                            count=len(batch))
    return Trajectories(
        "",
        traj_ids,
        scan_code,
        list(scans),
        np.array([rec[2] for rec in batch], dtype=np.float64),
        offsets,
        np.array(flat, dtype=np.int32),
        [rec[4] for rec in batch],
        list(intern),
        int_ids=plain_numbers(traj_ids),
    )


