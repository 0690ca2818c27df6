"""R2R-schema episode files (R2R, R4R, R2R-Last, augmentation) and FG-R2R."""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass, field
from pathlib import Path

from syfis.errors import DataError, Problem, ProblemSink
from syfis.graph import GraphStore
from syfis.jsonio import read_json


@dataclass(frozen=True)
class Episode:
    """One R2R path with its instructions. ``heading`` is radians, 0 = +y, clockwise positive."""

    scan: str
    path_id: str
    path: list[str]
    heading: float
    instructions: list[str]
    distance: float | None = None

    def instr_id(self, j: int) -> str:
        return f"{self.path_id}_{j}"

    @property
    def instr_ids(self) -> list[str]:
        return [self.instr_id(j) for j in range(len(self.instructions))]


@dataclass(frozen=True)
class FgEpisode(Episode):
    """FG-R2R: per instruction, its sub-instructions (lemmatised tokens) and their path chunks.

    ``chunks[j][k]`` = (start, end), 0-based *inclusive* indices into ``path`` (converted from the
    file's 1-based indices); neighbouring chunks share their boundary viewpoint.
    """

    sub_instructions: list[list[list[str]]] = field(default_factory=list)
    chunks: list[list[tuple[int, int]]] = field(default_factory=list)


def _parse_episode(rec: object, i: int, file: Path, sink: ProblemSink, require_path: bool) -> Episode | None:
    where = f"record {i}"
    if not isinstance(rec, dict):
        sink.add(file, where, "record is not an object")
        return None
    path_id = rec.get("path_id", rec.get("id"))
    where = f"record {i} (path_id {path_id})"
    scan = rec.get("scan")
    path = rec.get("path")
    heading = rec.get("heading")
    instructions = rec.get("instructions")
    ok = True
    if not isinstance(scan, str) or not scan:
        sink.add(file, where, "missing or non-string 'scan'")
        ok = False
    if path_id is None:
        sink.add(file, where, "missing 'path_id'")
        ok = False
    if not (isinstance(path, list) and all(isinstance(v, str) for v in path)):
        sink.add(file, where, "'path' must be a list of viewpoint ids")
        ok = False
    elif not path:
        sink.add(file, where, "empty 'path'")
        ok = False
    elif require_path and len(path) < 2:
        sink.add(file, where, "path has a single viewpoint: nothing to navigate",
                 "the test split holds only start viewpoints; use a split with full paths")
        ok = False
    if not isinstance(heading, (int, float)) or not math.isfinite(heading):
        sink.add(file, where, "'heading' must be a finite number (radians)")
        ok = False
    if not isinstance(instructions, list) or not all(isinstance(s, str) for s in instructions):
        sink.add(file, where, "'instructions' must be a list of strings")
        ok = False
    elif not instructions or not any(s.strip() for s in instructions):
        sink.add(file, where, "empty instruction list")
        ok = False
    distance = rec.get("distance")
    if distance is not None and not isinstance(distance, (int, float)):
        sink.add(file, where, "'distance' must be a number")
        ok = False
    if not ok:
        return None
    return Episode(scan, str(path_id), list(path), float(heading), list(instructions),
                   None if distance is None else float(distance))


def read_episodes(
    path: str | Path, sink: ProblemSink | None = None, require_path: bool = False
) -> list[Episode]:
    """Read an R2R-schema JSON list. Strict by default: the first bad record is a :class:`DataError`."""
    path = Path(path)
    sink = sink or ProblemSink(strict=True)
    try:
        data = read_json(path)
    except DataError as e:
        if sink.strict:
            raise
        sink.problems.append(e.problem)
        return []
    if not isinstance(data, list):
        sink.add(path, "", "expected a JSON list of episodes")
        return []
    episodes = []
    for i, rec in enumerate(data):
        ep = _parse_episode(rec, i, path, sink, require_path)
        if ep is not None:
            episodes.append(ep)
    return episodes


def check_episodes_against_graphs(episodes: list[Episode], graphs: GraphStore, file: str | Path,
                                  sink: ProblemSink) -> None:
    """Every scan is known, every viewpoint is in its graph, every step is an edge."""
    for ep in episodes:
        where = f"path_id {ep.path_id}"
        if ep.scan not in graphs:
            sink.add(file, where, f"unknown scan {ep.scan!r} (no connectivity file)")
            continue
        graph = graphs[ep.scan]
        missing = [vp for vp in ep.path if vp not in graph]
        if missing:
            sink.add(file, where, f"viewpoint {missing[0]} is not an included viewpoint of scan {ep.scan}")
            continue
        for k, (a, b) in enumerate(zip(ep.path, ep.path[1:], strict=False)):
            if not graph.has_edge(a, b):
                sink.add(file, f"{where} step {k}", f"{a} -> {b} is not an edge of scan {ep.scan}",
                         "the path and the connectivity graph disagree")


def read_fgr2r(path: str | Path) -> tuple[list[FgEpisode], list[Problem]]:
    """Read FG-R2R; returns the episodes and the skipped instructions or records.

    The documented policy is to skip, count and report: an instruction whose sub-instruction and
    chunk counts differ keeps its text but gets empty ``sub_instructions[j]`` and ``chunks[j]``.
    A file that is not valid JSON is a :class:`DataError`.
    """
    path = Path(path)
    sink = ProblemSink(strict=False)
    data = read_json(path)
    if not isinstance(data, list):
        raise DataError(path, "", "expected a JSON list of FG-R2R episodes")
    out: list[FgEpisode] = []
    for i, rec in enumerate(data):
        base = _parse_episode(rec, i, path, sink, require_path=True)
        if base is None:
            continue
        where = f"record {i} (path_id {base.path_id})"
        raw = rec.get("new_instructions")
        try:
            subs = ast.literal_eval(raw) if isinstance(raw, str) else raw
        except (ValueError, SyntaxError):
            sink.add(path, where, "'new_instructions' is not a Python literal list")
            continue
        chunk_view = rec.get("chunk_view")
        if not isinstance(subs, list) or not isinstance(chunk_view, list):
            sink.add(path, where, "'new_instructions' and 'chunk_view' must be lists")
            continue
        sub_out: list[list[list[str]]] = []
        chunk_out: list[list[tuple[int, int]]] = []
        n = len(base.path)
        for j in range(len(base.instructions)):
            s = subs[j] if j < len(subs) else None
            c = chunk_view[j] if j < len(chunk_view) else None
            if s is None or c is None or len(s) != len(c):
                ns = "none" if s is None else len(s)
                nc = "none" if c is None else len(c)
                sink.add(path, f"{where} instruction {j}",
                         f"{ns} sub-instructions but {nc} chunks: instruction skipped")
                sub_out.append([])
                chunk_out.append([])
                continue
            chunks = []
            valid = True
            for pair in c:
                if not (isinstance(pair, list) and len(pair) == 2 and 1 <= pair[0] <= pair[1] <= n):
                    valid = False
                    break
                chunks.append((pair[0] - 1, pair[1] - 1))
            if not valid:
                sink.add(path, f"{where} instruction {j}",
                         f"chunk {pair!r} is not a 1-based inclusive range within the {n}-viewpoint path")
                sub_out.append([])
                chunk_out.append([])
                continue
            sub_out.append([[str(t) for t in sub] for sub in s])
            chunk_out.append(chunks)
        out.append(FgEpisode(**base.__dict__, sub_instructions=sub_out, chunks=chunk_out))
    return out, sink.problems
