"""Checking a chunk of trajectories against the navigation graphs (stage 1's middle step).

Every viewpoint must be an included viewpoint of its scan and every move must go to a candidate of
its viewpoint; paths and moves become ids of the catalog's running index. A well-formed record the
graphs cannot support is skipped with a named, counted reason (``SKIP_*``).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from syfis.builder.ids import SeenIds, plain_numbers
from syfis.builder.trajectories import Trajectories
from syfis.builder.world import GraphCatalog
from syfis.counts import Counts

SKIP_UNKNOWN_SCAN = "unknown_scan"
SKIP_UNKNOWN_VIEWPOINT = "unknown_viewpoint"
SKIP_SINGLE_VIEWPOINT = "path_of_length_1"
SKIP_NOT_A_CANDIDATE = "target_not_among_candidates"
SKIP_DUPLICATE_ID = "duplicate_traj_id"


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
        skipped.add(reason, example=f"path_id {trajs.id_at(i)}: {detail}")

    numbers = trajs.int_ids if trajs.int_ids is not None else plain_numbers(trajs.ids())
    texts = trajs.ids() if (numbers < 0).any() else []  # only ids that are not plain numbers are read
    for i in np.flatnonzero(seen.repeated(texts, numbers)):
        skip(int(i), SKIP_DUPLICATE_ID, "the id appears earlier in the file; the first one is kept")
    # The chunk's scans in name order (the catalog numbers scans in the order they are added).
    used = np.zeros(len(trajs.scans), dtype=bool)
    used[trajs.scan_code] = True
    scan_names = sorted(trajs.scans[c] for c in np.flatnonzero(used).tolist())
    catalog.add(scan_names)
    index = catalog.running()
    scan_row = {s: r for r, s in enumerate(scan_names)}
    row_of_code = np.array([scan_row.get(name, -1) for name in trajs.scans], dtype=np.int32)
    traj_scan = row_of_code[trajs.scan_code]
    unknown_scan = np.array([s not in index.graphs for s in scan_names], dtype=bool)
    for i in np.flatnonzero(keep & unknown_scan[traj_scan]):
        skip(int(i), SKIP_UNKNOWN_SCAN, f"scan {trajs.scans[trajs.scan_code[i]]!r} has no connectivity file")
    # Interned viewpoint -> gid, per scan (a viewpoint id is only meaningful inside its scan): one
    # lookup per distinct (scan, name) pair of the chunk.
    lengths = trajs.lengths()
    width = max(1, len(trajs.names))
    pairs, inverse = _distinct(np.repeat(traj_scan.astype(np.int64), lengths) * width + trajs.path,
                               len(scan_names) * width)
    rows, name_at = np.divmod(pairs, width)
    number = {scan: i for i, scan in enumerate(index.scans)}
    scan_number = np.array([number.get(scan, -1) for scan in scan_names] or [-1], dtype=np.int64)
    names = pa.array(trajs.names, pa.string()) if trajs.names else pa.array([""], pa.string())
    pair_gid = index.gids_of(scan_number[rows], names.take(pa.array(name_at))).astype(np.int32)
    gid_path = pair_gid[inverse]
    unknown = np.add.reduceat((gid_path < 0).astype(np.int32), trajs.path_offsets[:-1]) if n else np.zeros(0)
    for i in np.flatnonzero(keep & (unknown > 0)):
        a, b = trajs.path_offsets[i], trajs.path_offsets[i + 1]
        bad = trajs.names[trajs.path[a + int(np.argmax(gid_path[a:b] < 0))]]
        scan = trajs.scans[trajs.scan_code[i]]
        skip(int(i), SKIP_UNKNOWN_VIEWPOINT, f"viewpoint {bad} is not an included viewpoint of {scan}")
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
        trajs.scan_code,
        trajs.scans,
        trajs.heading,
        trajs.path_offsets,
        gid_path,
        trajs.instructions,
        edges=edge_at,
        int_ids=numbers,
    )
    return resolved if keep.all() else resolved.subset(np.flatnonzero(keep))
