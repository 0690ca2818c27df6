"""R2R navigation metrics over metric graph distances, and scoring of submission files.

Definitions (``d`` = shortest-path distance on the navigation graph in metres, ``R`` = the reference
path, ``Q`` = the agent's visited viewpoints with consecutive repeats removed, goal = ``R[-1]``):

- **NE** navigation error: ``d(Q[-1], goal)``.
- **SR** success: ``NE < 3`` m.  **OSR** oracle success: ``min_q d(q, goal) < 3``.
- **SPL** (Anderson et al. 2018): ``SR · ℓ / max(ℓ, PL(Q))``, ``ℓ = d(R[0], goal)``, ``PL`` the sum
  of ``d`` between consecutive viewpoints.
- **nDTW** (Ilharco et al. 2019): ``exp(-DTW(R, Q) / (|R| · 3))`` with ``d`` as the DTW cost;
  **sDTW** = ``SR · nDTW``.
- **CLS** (Jain et al. 2019): ``PC · EPL / (EPL + |EPL − PL(Q)|)`` with path coverage
  ``PC = mean_{r∈R} exp(-min_q d(r, q) / 3)`` and expected length ``EPL = PC · PL(R)``.

A submission file is the standard
``[{"instr_id": ..., "trajectory": [[viewpoint, heading, elevation], ...]}]``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from syfis.errors import DataError
from syfis.io.jsonio import read_json
from syfis.world.episodes import Episode
from syfis.world.graph import NavGraph

SUCCESS_DISTANCE = 3.0
DTW_THRESHOLD = 3.0
CLS_THRESHOLD = 3.0
METRIC_NAMES = ("NE", "SR", "SPL", "OSR", "nDTW", "sDTW", "CLS")


@dataclass(frozen=True)
class EpisodeScore:
    instr_id: str
    NE: float
    SR: float
    SPL: float
    OSR: float
    nDTW: float
    sDTW: float
    CLS: float
    path_length: float
    steps: int


def dedup_consecutive(path: Sequence[str]) -> list[str]:
    """Drop consecutive repeats (a turn in place stays at the same viewpoint)."""
    out: list[str] = []
    for vp in path:
        if not out or out[-1] != vp:
            out.append(vp)
    return out


def path_length(graph: NavGraph, path: Sequence[str]) -> float:
    return sum(graph.distance(a, b) for a, b in zip(path, path[1:], strict=False))


def dtw(graph: NavGraph, reference: Sequence[str], query: Sequence[str]) -> float:
    """Dynamic time warping cost between two viewpoint sequences, with graph distances as cost."""
    n, m = len(reference), len(query)
    table = np.full((n + 1, m + 1), np.inf)
    table[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            cost = graph.distance(reference[i - 1], query[j - 1])
            table[i, j] = cost + min(table[i - 1, j], table[i, j - 1], table[i - 1, j - 1])
    return float(table[n, m])


def ndtw(
    graph: NavGraph, reference: Sequence[str], query: Sequence[str], threshold: float = DTW_THRESHOLD
) -> float:
    return math.exp(-dtw(graph, reference, query) / (len(reference) * threshold))


def cls(
    graph: NavGraph, reference: Sequence[str], query: Sequence[str], threshold: float = CLS_THRESHOLD
) -> float:
    """Coverage weighted by Length Score (Jain et al. 2019)."""
    coverage = float(
        np.mean([math.exp(-min(graph.distance(r, q) for q in query) / threshold) for r in reference])
    )
    expected = coverage * path_length(graph, reference)
    if expected == 0.0:
        # Only a one-viewpoint reference with zero coverage; nothing was expected and nothing reached.
        return 0.0
    return coverage * expected / (expected + abs(expected - path_length(graph, query)))


def score_trajectory(
    graph: NavGraph, reference: Sequence[str], visited: Sequence[str], instr_id: str = ""
) -> EpisodeScore:
    """All metrics of one episode; ``visited`` may repeat viewpoints (turns in place)."""
    query = dedup_consecutive(visited)
    goal = reference[-1]
    ne = graph.distance(query[-1], goal)
    success = float(ne < SUCCESS_DISTANCE)
    oracle = float(min(graph.distance(q, goal) for q in query) < SUCCESS_DISTANCE)
    shortest = graph.distance(reference[0], goal)
    length = path_length(graph, query)
    spl = success * shortest / max(shortest, length) if max(shortest, length) > 0 else success
    nd = ndtw(graph, reference, query)
    return EpisodeScore(
        instr_id,
        ne,
        success,
        spl,
        oracle,
        nd,
        success * nd,
        cls(graph, reference, query),
        length,
        len(query) - 1,
    )


def summarize(scores: Sequence[EpisodeScore]) -> dict[str, float]:
    """Means of every metric (SR, SPL, ... as fractions in [0, 1]) plus the count and mean path length."""
    if not scores:
        raise ValueError("no episodes to summarize")
    out = {name: float(np.mean([getattr(s, name) for s in scores])) for name in METRIC_NAMES}
    out["path_length"] = float(np.mean([s.path_length for s in scores]))
    out["steps"] = float(np.mean([s.steps for s in scores]))
    out["episodes"] = float(len(scores))
    return out


# --- submission files ---------------------------------------------------------------------------


def _trajectory_viewpoints(entry: object, where: str, file: str) -> list[str]:
    if not isinstance(entry, list) or not entry:
        raise DataError(
            file, where, "'trajectory' must be a non-empty list of [viewpoint, heading, elevation]"
        )
    out = []
    for k, step in enumerate(entry):
        vp = step[0] if isinstance(step, (list, tuple)) and step else step
        if not isinstance(vp, str):
            raise DataError(
                file,
                f"{where} step {k}",
                f"expected [viewpoint, heading, elevation] with a string viewpoint, got {step!r}",
            )
        out.append(vp)
    return out


def parse_predictions(predictions: object, file: str = "<predictions>") -> dict[str, list[str]]:
    """instr_id -> visited viewpoints, checking the submission structure."""
    if not isinstance(predictions, list):
        raise DataError(file, "", "a predictions file must be a JSON list of {instr_id, trajectory}")
    out: dict[str, list[str]] = {}
    for i, rec in enumerate(predictions):
        if not isinstance(rec, dict) or "instr_id" not in rec or "trajectory" not in rec:
            raise DataError(file, f"record {i}", "each prediction needs 'instr_id' and 'trajectory'")
        instr_id = str(rec["instr_id"])
        where = f"record {i} (instr_id {instr_id})"
        if instr_id in out:
            raise DataError(file, where, "duplicate instr_id", "submit one trajectory per instruction")
        out[instr_id] = _trajectory_viewpoints(rec["trajectory"], where, file)
    return out


def check_moves(graph: NavGraph, visited: Sequence[str], file: str, where: str) -> None:
    """Every move is along a graph edge, and no visited viewpoint is cut off, as the official R2R eval
    requires (a "teleport" start -> goal would otherwise score SR 1, SPL 1; an edgeless viewpoint gives
    NE = inf). Staying at a viewpoint (a turn in place) is a repeat, not a move."""
    for k, vp in enumerate(visited):
        if not graph.neighbors.get(vp):
            raise DataError(
                file,
                f"{where} step {k}",
                f"viewpoint {vp} has no navigable edge in scan {graph.scan}",
                "an agent can neither reach nor leave it; predict viewpoints of the navigation graph",
            )
        prev = visited[k - 1] if k else vp
        if vp != prev and not (graph.has_edge(prev, vp) or graph.has_edge(vp, prev)):
            raise DataError(
                file,
                f"{where} step {k}",
                f"{prev} -> {vp} is not an edge of scan {graph.scan} (a teleport)",
                "consecutive viewpoints must be neighbours; list every viewpoint the agent passes",
            )


def _name_some(ids: Sequence[str], limit: int = 5) -> str:
    shown = ", ".join(sorted(ids)[:limit])
    return shown + (f", … ({len(ids)} in all)" if len(ids) > limit else "")


def score_predictions(
    predictions: object,
    episodes: Sequence[Episode],
    graphs: Mapping[str, NavGraph],
    file: str = "<predictions>",
    allow_missing: bool = False,
) -> tuple[dict[str, float], list[EpisodeScore]]:
    """Score a submission against R2R-schema episodes. Every instr_id must be known and, unless
    ``allow_missing``, every episode instruction must have a prediction.
    Returns (means, per-instruction scores in episode order)."""
    trajectories = parse_predictions(predictions, file)
    by_id: dict[str, Episode] = {}
    for ep in episodes:
        for instr_id in ep.instr_ids:
            by_id[instr_id] = ep
    unknown = [i for i in trajectories if i not in by_id]
    if unknown:
        raise DataError(
            file,
            "",
            f"{len(unknown)} instr_id(s) are not in the split's episodes: {_name_some(unknown)}",
            "score against the split the predictions were made on",
        )
    missing = [i for i in by_id if i not in trajectories]
    if missing and not allow_missing:
        raise DataError(
            file,
            "",
            f"{len(missing)} instruction(s) of the split have no prediction: {_name_some(missing)}",
            "predict every instruction of the split",
        )
    scores = []
    for instr_id, ep in by_id.items():
        if instr_id not in trajectories:
            continue
        visited = trajectories[instr_id]
        graph = graphs[ep.scan]
        where = f"instr_id {instr_id}"
        bad = [vp for vp in visited if vp not in graph]
        if bad:
            raise DataError(file, where, f"viewpoint {bad[0]} is not an included viewpoint of scan {ep.scan}")
        if visited[0] != ep.path[0]:
            raise DataError(
                file, where, f"trajectory starts at {visited[0]} but the episode starts at {ep.path[0]}"
            )
        check_moves(graph, visited, file, where)
        scores.append(score_trajectory(graph, ep.path, visited, instr_id))
    if not scores:
        raise DataError(file, "", "no predictions to score")
    return summarize(scores), scores


def score_predictions_file(
    path: str | Path, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], allow_missing: bool = False
) -> tuple[dict[str, float], list[EpisodeScore]]:
    return score_predictions(read_json(Path(path)), episodes, graphs, str(path), allow_missing)


def score_rows(scores: Sequence[EpisodeScore]) -> list[dict]:
    return [asdict(s) for s in scores]
