"""Which views a build needs detected (docs/design.md §4)."""

from __future__ import annotations

from collections.abc import Iterable

from syfis.errors import DataError
from syfis.world.episodes import Episode
from syfis.world.graph import GraphStore, agent_views

ViewKey = tuple[str, str, int]
VIEWS_PER_VIEWPOINT = 36


def views_needed(graphs: GraphStore, episodes: list[Episode]) -> list[ViewKey]:
    """The pointId of every candidate of every path viewpoint and the agent's view at each path end.

    Sorted and unique. A path through an unknown scan, viewpoint or edge is a :class:`DataError`.
    """
    needed: set[ViewKey] = set()
    for ep in episodes:
        if ep.scan not in graphs:
            raise DataError(graphs.path_of(ep.scan), f"path_id {ep.path_id}",
                            f"unknown scan {ep.scan!r} (no connectivity file)")
        graph = graphs[ep.scan]
        for vp in ep.path:
            if vp not in graph:
                raise DataError(graphs.path_of(ep.scan), f"path_id {ep.path_id}",
                                f"viewpoint {vp} is not an included viewpoint of scan {ep.scan}",
                                "check the episodes with `syfis validate`")
            for cand in graph.candidates(vp):
                needed.add((ep.scan, vp, cand.point_id))
        try:
            end_view = agent_views(graph, ep.path, ep.heading)[-1]
        except KeyError as e:
            raise DataError(graphs.path_of(ep.scan), f"path_id {ep.path_id}", str(e).strip("'\""),
                            "the path and the connectivity graph disagree") from None
        needed.add((ep.scan, ep.path[-1], end_view))
    return sorted(needed)


def all_views(graphs: GraphStore, scans: Iterable[str] | None = None) -> list[ViewKey]:
    """All 36 views of every included viewpoint of ``scans`` (default: every scan)."""
    out: list[ViewKey] = []
    for scan in sorted(scans if scans is not None else graphs.scans()):
        for vp in sorted(graphs[scan].viewpoints):
            out.extend((scan, vp, ix) for ix in range(VIEWS_PER_VIEWPOINT))
    return out
