"""FG-R2R sub-instruction chunks carried onto R4R's joined paths (written as an FG-R2R-format file).

A joined path is ``first[:-1] + segment + second[1:]``, where ``segment`` runs from first's goal to
second's start (one viewpoint when they coincide). Viewpoint k of first stays at index k; viewpoint k
of second moves to ``len(first) + len(segment) - 2 + k``. The connecting segment is described by no
sub-instruction: it is given to the *last sub-instruction of the first instruction*, whose chunk is
stretched from first's goal to second's start, so chunks still cover the path and neighbouring chunks
still share their boundary viewpoint (the agent is "finishing the first instruction" until it reaches
the place where the second begins).
"""

from __future__ import annotations

import json
from pathlib import Path

from syfis.io.atomicfile import write_text_atomic
from syfis.world.episodes import FgEpisode


def shift_chunks(
    first: list[tuple[int, int]], second: list[tuple[int, int]], first_len: int, segment_len: int
) -> list[tuple[int, int]]:
    """0-based inclusive chunks of the joined instruction, from those of its two halves."""
    goal = first_len - 1
    offset = first_len + segment_len - 2
    out = [(a, b) for a, b in first[:-1]]
    a, b = first[-1]
    out.append((a, offset if b == goal else b))
    out.extend((a + offset, b + offset) for a, b in second)
    return out


def fg_r4r_records(r4r: list[dict], fg: list[FgEpisode], r2r_paths: dict[str, list[str]]) -> list[dict]:
    """FG-R2R-format records for the R4R records whose two halves both have FG-R2R alignments.

    ``r2r_paths`` maps R2R path ids to their paths (to find the segment length); an FG record whose path
    differs from R2R's is not used. Instructions whose half lacks chunks get empty lists (the FG-R2R
    reader then gives them no chunks, as for such instructions in FG-R2R itself).
    """
    by_id = {ep.path_id: ep for ep in fg}
    out = []
    for rec in r4r:
        a = by_id.get(str(rec["first_path_id"]))
        b = by_id.get(str(rec["second_path_id"]))
        if a is None or b is None or a.path != r2r_paths.get(a.path_id) or b.path != r2r_paths.get(b.path_id):
            continue
        segment_len = len(rec["path"]) - len(a.path) - len(b.path) + 2
        subs: list[list[list[str]]] = []
        chunks: list[list[list[int]]] = []
        for i in range(len(a.instructions)):
            for j in range(len(b.instructions)):
                ca = a.chunks[i] if i < len(a.chunks) else []
                cb = b.chunks[j] if j < len(b.chunks) else []
                if not ca or not cb:
                    subs.append([])
                    chunks.append([])
                    continue
                subs.append(a.sub_instructions[i] + b.sub_instructions[j])
                joined = shift_chunks(ca, cb, len(a.path), segment_len)
                chunks.append([[s + 1, e + 1] for s, e in joined])  # the file's 1-based indices
        out.append({**rec, "new_instructions": repr(subs), "chunk_view": chunks})
    return out


def write_fg_r4r(records: list[dict], out: str | Path) -> Path:
    # compact: nine joined instructions per path make an indented file ten times larger
    return write_text_atomic(json.dumps(records, sort_keys=True), out)
