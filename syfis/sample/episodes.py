"""Connectivity records, sampled shortest paths and their R2R / FG-R2R records for a sample house."""

from __future__ import annotations

import math
import random

from syfis.errors import ProblemSink
from syfis.runtime.determinism import stable_seed
from syfis.sample.cues import ViewEvidence
from syfis.sample.house import House
from syfis.sample.instructions import Instruction, lemma_tokens, make_instruction, path_facts
from syfis.world.graph import NavGraph, parse_connectivity

MIN_MOVES = 4
MAX_MOVES = 7
CROSS_FLOOR_SHARE = 0.3  # share of paths that must take the stairs


def _g6(v: float) -> float:
    """Six significant digits, like the poses of the real connectivity files."""
    return float(f"{v:.6g}")


def pose_of(x: float, y: float, z: float, yaw: float) -> list[float]:
    """Camera-to-world 4×4 row-major: camera x right, y down, z forward (yawed about world z)."""
    c, s = math.cos(yaw), math.sin(yaw)
    rows = [[c, 0.0, -s, x], [s, 0.0, c, y], [0.0, -1.0, 0.0, z], [0.0, 0.0, 0.0, 1.0]]
    return [_g6(v) if not float(v).is_integer() else int(v) for row in rows for v in row]


def connectivity_records(house: House) -> list[dict]:
    """The ``<scan>_connectivity.json`` list: one record per viewpoint, in file order."""
    n = len(house.viewpoints)
    unobstructed = [[False] * n for _ in range(n)]
    visible = [[False] * n for _ in range(n)]
    for i, j in house.edges:
        unobstructed[i][j] = unobstructed[j][i] = True
    for i, j in house.visible | house.edges:
        visible[i][j] = visible[j][i] = True
    return [
        {
            "image_id": vp.vid,
            "pose": pose_of(vp.x, vp.y, vp.z, vp.heading),
            "included": vp.included,
            "visible": visible[i],
            "unobstructed": unobstructed[i],
            "height": vp.height,
        }
        for i, vp in enumerate(house.viewpoints)
    ]


def house_graph(house: House, records: list[dict]) -> NavGraph:
    """The graph exactly as :func:`syfis.world.graph.load_graph` would read the written file."""
    graph = parse_connectivity(
        records, house.scan, f"{house.scan}_connectivity.json", ProblemSink(strict=True)
    )
    assert graph is not None
    return graph


def sample_paths(
    house: House, graph: NavGraph, count: int, rng: random.Random, taken: set[tuple[str, str]]
) -> list[tuple[list[str], float]]:
    """``count`` distinct shortest paths of 4–7 moves with a random start heading each.

    About a third must change floors, so UP and DOWN moves are common. Start and goal are never on
    the flight itself. ``taken`` holds the (start, goal) pairs already used in this house.
    """
    by_id = house.by_id()
    ends = [vp for vp in graph.viewpoints if by_id[vp].kind != "stair"]
    out: list[tuple[list[str], float]] = []
    for _ in range(count * 3):
        if len(out) == count:
            break
        want_cross = rng.random() < CROSS_FLOOR_SHARE
        for _ in range(300):
            start, goal = rng.choice(ends), rng.choice(ends)
            if start == goal or (start, goal) in taken:
                continue
            if (by_id[start].floor != by_id[goal].floor) != want_cross:
                continue
            path = graph.shortest_path(start, goal)
            if MIN_MOVES <= len(path) - 1 <= MAX_MOVES:
                taken.add((start, goal))
                out.append((path, round(rng.uniform(0.0, 2 * math.pi), 3)))
                break
    return out


def path_instructions(
    house: House,
    graph: NavGraph,
    path: list[str],
    heading: float,
    path_id: int,
    seed: int,
    evidence: ViewEvidence | None = None,
) -> list[Instruction]:
    """The three instructions of a path, each from its own seeded generator."""
    facts = path_facts(house, graph, path, heading, evidence)
    return [
        make_instruction(
            facts, random.Random(stable_seed("syfis-sample-instr", seed, house.scan, path_id, j))
        )
        for j in range(3)
    ]


def episode_record(
    house: House,
    graph: NavGraph,
    path: list[str],
    heading: float,
    path_id: int,
    seed: int,
    test: bool = False,
    evidence: ViewEvidence | None = None,
) -> tuple[dict, dict]:
    """The R2R record and the FG-R2R record of one path (three instructions each); with ``evidence``
    (the ablation world) the instructions cue the path's motion-ambiguous moves."""
    instructions = path_instructions(house, graph, path, heading, path_id, seed, evidence)
    texts = [ins.text for ins in instructions]
    if test:
        r2r = {
            "scan": house.scan,
            "path_id": path_id,
            "path": path[:1],
            "heading": heading,
            "instructions": texts,
        }
    else:
        r2r = {
            "distance": round(graph.path_length(path), 2),
            "scan": house.scan,
            "path_id": path_id,
            "path": path,
            "heading": heading,
            "instructions": texts,
        }
    subs = [[lemma_tokens(sub) for sub in ins.sub_texts] for ins in instructions]
    fg = dict(r2r)
    fg["new_instructions"] = repr(subs)
    fg["chunk_view"] = [[list(c) for c in ins.chunks] for ins in instructions]
    return r2r, fg
