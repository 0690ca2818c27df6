"""Room-for-Room (R4R, Jain et al. ACL 2019) derived from R2R, record for record as the official generator.

The official generator is ``r4r/r4r_generate_data.py`` in google-research/google-research. Facts it fixes:

- Per scan (scans in order of first appearance in the R2R file), every *ordered* pair (first, second) of
  R2R paths — a path with itself included — is a candidate; pairs are visited first-major, in file order.
- The pair is joined when the metric shortest-path distance from first's goal to second's start is at
  most ``distance_threshold`` (3.0 m by convention) and, optionally, when the heading difference
  ``|second.heading - (atan2(dy, dx) mod 2π)|`` of first's last step (dx, dy) is at most
  ``heading_threshold`` (off by convention). The distance check comes first.
- Edge weights are the Euclidean distances between the connectivity poses (x, y, z at pose[3, 7, 11])
  in float64; distances are networkx Dijkstra sums from the source outwards, so borderline pairs (many
  sit within millimetres of 3.0 m) depend on the summation order, which :class:`DijkstraGraph` copies.
- The connecting segment is the shortest path between the two, as networkx's Dijkstra finds it (its
  tie-breaking copied too); the joined path is ``first[:-1] + segment + second[1:]``.
- Instructions: every instruction of first concatenated with every instruction of second (first-major),
  with *nothing* in between (``x + y``); R2R texts mostly end in a blank, so most joins read naturally.
- Record fields: ``path, distance (first + segment + second), instructions, heading (first's), path_id
  (index in the output), scan, shortest_path_distance, shortest_path (start to final goal),
  first_path_id, second_path_id``; the file is ``json.dump(indent=2, sort_keys=True, separators=(',',
  ': '))``.

One deliberate difference: a pair whose second start is unreachable from first's goal (the official
code raises ``KeyError``) is skipped and counted as ``unreachable``.
"""

from __future__ import annotations

import heapq
import itertools
import json
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from syfis.errors import DataError, ProblemSink
from syfis.io.atomicfile import write_text_atomic
from syfis.world.graph import GraphStore, NavGraph

DISTANCE_THRESHOLD = 3.0  # metres; the README's convention (the script's flag default is off)
OFFICIAL_JOIN = ""


class DijkstraGraph:
    """One scan's undirected graph with networkx's adjacency order and Dijkstra, for identical sums and paths.

    The official code builds ``nx.from_numpy_matrix(unobstructed[included][:, included])`` and relabels it
    (which copies the graph edge by edge); the neighbour order that results decides which of two equally
    short paths Dijkstra keeps, so both steps are replayed here.
    """

    def __init__(self, graph: NavGraph) -> None:
        self.graph = graph
        order = graph.viewpoints
        first: dict[str, dict[str, None]] = {v: {} for v in order}
        for v in order:  # from_numpy_matrix: nonzero entries row-major; add_edge sets both directions
            for u in graph.neighbors[v]:
                first[v].setdefault(u, None)
                first[u].setdefault(v, None)
        self.adj: dict[str, dict[str, float]] = {v: {} for v in order}
        done: set[str] = set()
        for v in order:  # relabel_nodes(copy=True): re-adds the edges in Graph.edges order
            for u in first[v]:
                if u not in done:
                    w = graph.edge_length(v, u)
                    self.adj[v].setdefault(u, w)
                    self.adj[u].setdefault(v, w)
            done.add(v)
        self._cache: dict[str, tuple[dict[str, float], dict[str, list[str]]]] = {}

    def from_source(self, source: str) -> tuple[dict[str, float], dict[str, list[str]]]:
        """Distances and paths from ``source`` to every reachable node (networkx ``single_source_dijkstra``).

        Distances accumulate from the source outwards (``dist[v] + w``); the source's own distance is the
        integer 0, as in networkx (it is written as ``0`` when a path returns to its start).
        """
        hit = self._cache.get(source)
        if hit is not None:
            return hit
        dist: dict[str, float] = {}
        seen: dict[str, float] = {source: 0}
        paths: dict[str, list[str]] = {source: [source]}
        counter = itertools.count()
        fringe: list[tuple[float, int, str]] = [(0, next(counter), source)]
        while fringe:
            d, _, v = heapq.heappop(fringe)
            if v in dist:
                continue
            dist[v] = d
            for u, cost in self.adj[v].items():
                vu = d + cost
                if u in dist:
                    continue
                if u not in seen or vu < seen[u]:
                    seen[u] = vu
                    heapq.heappush(fringe, (vu, next(counter), u))
                    paths[u] = paths[v] + [u]
        self._cache[source] = (dist, paths)
        return dist, paths


def last_step_heading_difference(graph: NavGraph, path: list[str], next_heading: float) -> float:
    """``|next_heading - (atan2(dy, dx) mod 2π)|`` of the last step of ``path`` (the official formula,
    which mixes R2R's heading convention with the mathematical one; kept as is for identical filtering)."""
    dx, dy = graph.position(path[-1])[:2] - graph.position(path[-2])[:2]
    return float(abs(next_heading - np.arctan2(dy, dx) % (2 * np.pi)))


@dataclass(frozen=True)
class R4RResult:
    records: list[dict]
    filtered: Counter  # distance / heading / unreachable

    @property
    def paths(self) -> int:
        return len(self.records)

    @property
    def instructions(self) -> int:
        return sum(len(r["instructions"]) for r in self.records)

    def summary(self) -> dict[str, float]:
        """The official script's closing statistics."""
        n = max(len(self.records), 1)
        return {
            "instructions": self.instructions,
            "paths": self.paths,
            "mean_distance": sum(r["distance"] for r in self.records) / n,
            "mean_shortest_path_distance": sum(r["shortest_path_distance"] for r in self.records) / n,
            "mean_path_steps": sum(len(r["path"]) for r in self.records) / n,
            "mean_shortest_path_steps": sum(len(r["shortest_path"]) for r in self.records) / n,
            "distance_filtered": self.filtered["distance"],
            "heading_filtered": self.filtered["heading"],
            "unreachable": self.filtered["unreachable"],
        }


def join_instructions(first: str, second: str, join: str | None = OFFICIAL_JOIN) -> str:
    """``first + second`` as the official code; with ``join=None`` the clean form ``"a. B"`` (one blank)."""
    if join is None:
        return f"{first.rstrip()} {second.strip()}"
    return first + join + second


def derive_r4r(
    r2r: list[dict],
    graphs: GraphStore | Mapping[str, NavGraph],
    distance_threshold: float | None = DISTANCE_THRESHOLD,
    heading_threshold: float | None = None,
    join: str | None = OFFICIAL_JOIN,
) -> R4RResult:
    """R4R records from already-checked R2R records (see :func:`read_r2r_for_r4r`)."""
    by_scan: dict[str, list[dict]] = {}
    for rec in r2r:
        by_scan.setdefault(rec["scan"], []).append(rec)
    out: list[dict] = []
    filtered: Counter = Counter()
    for scan, values in by_scan.items():
        graph = graphs[scan]
        dg = DijkstraGraph(graph)
        for first in values:
            end = first["path"][-1]
            from_end, paths_from_end = dg.from_source(end)
            for second in values:
                start = second["path"][0]
                gap = from_end.get(start)
                if gap is None:
                    filtered["unreachable"] += 1
                    continue
                if distance_threshold is not None and gap > distance_threshold:
                    filtered["distance"] += 1
                    continue
                if heading_threshold is not None and (
                    last_step_heading_difference(graph, first["path"], second["heading"]) > heading_threshold
                ):
                    filtered["heading"] += 1
                    continue
                source, target = first["path"][0], second["path"][-1]
                sp_dist, sp_paths = dg.from_source(source)
                out.append({
                    "path": first["path"][:-1] + paths_from_end[start] + second["path"][1:],
                    "distance": first["distance"] + gap + second["distance"],
                    "instructions": [join_instructions(x, y, join)
                                     for x in first["instructions"] for y in second["instructions"]],
                    "heading": first["heading"],
                    "path_id": len(out),
                    "scan": scan,
                    "shortest_path_distance": sp_dist[target],
                    "shortest_path": sp_paths[target],
                    "first_path_id": first["path_id"],
                    "second_path_id": second["path_id"],
                })
    return R4RResult(out, filtered)


def read_r2r_for_r4r(file: str | Path, graphs: GraphStore | Mapping[str, NavGraph]) -> list[dict]:
    """The raw records of an R2R file, checked: full paths on the graphs and a ``distance`` on each.

    Raw records (not :class:`~syfis.world.episodes.Episode`) so ids and numbers are written back untouched.
    """
    from syfis.io.jsonio import read_json
    from syfis.world.episodes import check_episodes_against_graphs, parse_episodes

    file = Path(file)
    data = read_json(file)
    sink = ProblemSink(strict=True)
    episodes = parse_episodes(data, file, sink, require_path=True)
    check_episodes_against_graphs(episodes, graphs, file, sink)
    for i, rec in enumerate(data):
        if not isinstance(rec.get("distance"), (int, float)):
            raise DataError(file, f"record {i} (path_id {rec.get('path_id')})",
                            "no 'distance': R4R sums the distances of the joined paths",
                            "derive R4R from a split with full paths (train, val_seen, val_unseen)")
    return data


def dump_r4r(records: list[dict]) -> str:
    """The official file's exact text (indent 2, sorted keys, no trailing newline)."""
    return json.dumps(records, indent=2, sort_keys=True, separators=(",", ": "))


def write_r4r(records: list[dict], out: str | Path) -> Path:
    return write_text_atomic(dump_r4r(records), out)
