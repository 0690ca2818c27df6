"""R2R-schema episode files (R2R, R4R, R2R-Last, augmentation) and FG-R2R."""

from __future__ import annotations

import ast
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from syfis.errors import DataError, Problem, ProblemSink
from syfis.io.jsonio import read_json
from syfis.world.graph import GraphStore, NavGraph

# R2R's recorded distances equal the camera-position path length within this many metres.
DISTANCE_TOLERANCE = 0.005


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


def _parse_episode(rec: object, i: int, file: Path, sink: ProblemSink, require_path: bool,
                   require_instructions: bool = True) -> Episode | None:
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
    if isinstance(heading, bool) or not isinstance(heading, (int, float)) or not math.isfinite(heading):
        sink.add(file, where, "'heading' must be a finite number (radians)")
        ok = False
    if not isinstance(instructions, list) or not all(isinstance(s, str) for s in instructions):
        sink.add(file, where, "'instructions' must be a list of strings")
        ok = False
    elif not instructions and require_instructions:
        sink.add(file, where, "empty instruction list", "every episode needs at least one instruction")
        ok = False
    else:
        for j, text in enumerate(instructions):
            if not text.strip():
                sink.add(file, f"{where} instruction {j}", "empty instruction text")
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
    path: str | Path, sink: ProblemSink | None = None, require_path: bool = False,
    require_instructions: bool = True,
) -> list[Episode]:
    """Read an R2R-schema JSON list. Strict by default: the first bad record is a :class:`DataError`.

    ``require_instructions=False`` is the rule of trajectory files (``syfis paths`` writes
    ``"instructions": []``; ``syfis build --trajectories`` accepts them): an empty list is allowed.
    """
    path = Path(path)
    sink = ProblemSink(strict=True) if sink is None else sink
    try:
        data = read_json(path)
    except DataError as e:
        if sink.strict:
            raise
        sink.problems.append(e.problem)
        return []
    return parse_episodes(data, path, sink, require_path, require_instructions)


def parse_episodes(data: object, path: str | Path, sink: ProblemSink, require_path: bool = False,
                   require_instructions: bool = True) -> list[Episode]:
    """Episodes of parsed R2R-schema JSON; every bad record is reported to ``sink`` and left out."""
    path = Path(path)
    if not isinstance(data, list):
        sink.add(path, "", "expected a JSON list of episodes")
        return []
    episodes = []
    for i, rec in enumerate(data):
        ep = _parse_episode(rec, i, path, sink, require_path, require_instructions)
        if ep is not None:
            episodes.append(ep)
    return episodes


def check_episodes_against_graphs(episodes: list[Episode], graphs: GraphStore | Mapping[str, NavGraph],
                                  file: str | Path, sink: ProblemSink) -> None:
    """Every scan is known, every viewpoint is an included node of its graph, every step is an edge.

    ``graphs`` is a :class:`GraphStore` or a mapping of already loaded graphs (``syfis validate``
    passes the graphs that loaded cleanly).
    """
    unreadable: set[str] = set()
    for ep in episodes:
        where = f"path_id {ep.path_id}"
        if ep.scan in unreadable:
            continue
        if ep.scan not in graphs:
            sink.add(file, where, f"unknown scan {ep.scan!r} (no connectivity/{ep.scan}_connectivity.json)",
                     "the episode file and the connectivity folder are from different datasets")
            continue
        try:
            graph = graphs[ep.scan]
        except DataError as e:
            unreadable.add(ep.scan)
            sink.add(file, where, f"the graph of scan {ep.scan} cannot be read ({e.problem.reason}); "
                     "paths of this scan were not checked")
            continue
        bad = False
        for k, vp in enumerate(ep.path):
            if vp in graph:
                continue
            bad = True
            if vp in graph.index:
                sink.add(file, where, f"path[{k}] {vp} is excluded from the graph of scan {ep.scan} "
                         "(included = false)")
            else:
                sink.add(file, where, f"path[{k}] {vp} is not a viewpoint of scan {ep.scan}")
        if bad:
            continue
        for k, (a, b) in enumerate(zip(ep.path, ep.path[1:], strict=False)):
            if not graph.has_edge(a, b):
                sink.add(file, f"{where} step {k}", f"{a} -> {b} is not an edge of scan {ep.scan}",
                         "the path and the connectivity graph disagree (unobstructed is false)")


def check_distances(episodes: list[Episode], graphs: GraphStore | Mapping[str, NavGraph], file: str | Path,
                    sink: ProblemSink, tolerance: float = DISTANCE_TOLERANCE) -> None:
    """Warn where a recorded ``distance`` differs from the metric length of the path.

    R2R's ``distance`` is the path length over camera positions; all official paths agree within 5 mm.
    Run it after :func:`check_episodes_against_graphs`: episodes that failed there are skipped.
    """
    for ep in episodes:
        if ep.distance is None or len(ep.path) < 2 or ep.scan not in graphs:
            continue
        try:
            graph = graphs[ep.scan]
        except DataError:
            continue
        if not all(graph.has_edge(a, b) for a, b in zip(ep.path, ep.path[1:], strict=False)):
            continue
        length = graph.path_length(ep.path)
        if abs(length - ep.distance) > tolerance:
            sink.warn(file, f"path_id {ep.path_id}",
                      f"'distance' is {ep.distance:.3f} m but the path is {length:.3f} m long")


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
                if s is None or c is None:
                    reason = (f"the record has {len(subs)} sub-instruction lists and {len(chunk_view)} chunk "
                              f"lists for {len(base.instructions)} instructions: instruction skipped")
                else:
                    reason = f"{len(s)} sub-instructions but {len(c)} chunks: instruction skipped"
                sink.warn(path, f"{where} instruction {j}", reason)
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
                sink.warn(path, f"{where} instruction {j}",
                          f"chunk {pair!r} is not a 1-based inclusive range within the {n}-viewpoint path: "
                          "instruction skipped")
                sub_out.append([])
                chunk_out.append([])
                continue
            sub_out.append([[str(t) for t in sub] for sub in s])
            chunk_out.append(chunks)
        out.append(FgEpisode(**base.__dict__, sub_instructions=sub_out, chunks=chunk_out))
    return out, sink.problems
