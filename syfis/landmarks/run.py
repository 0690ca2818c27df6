"""Filling a landmark table: skip cached views, detect the rest in batches, append parts, merge.

Under ``torchrun`` each rank detects a disjoint, deterministic slice of whole batches and writes its own
parts; rank 0 merges them into the same table a single process would have written.
"""

from __future__ import annotations

from collections import Counter
from contextlib import nullcontext
from pathlib import Path

from syfis.landmarks.detector import Detection, Detector, ViewKey, view_name
from syfis.landmarks.distributed import DistContext, dist_context, rank_slice
from syfis.landmarks.table import LandmarkTable, compact, read_table_if_present, write_part

# Detections are appended to the table in parts of about this many views.
CHUNK_VIEWS = 2048
EXAMPLES_PER_REASON = 20


class DetectionCounts(dict):
    """Counts of ``needed``, ``cached``, ``computed`` and of every skip reason.

    ``examples[reason]`` names (up to 20 of) the skipped views' files, ``total_skipped`` sums the reasons.
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.examples: dict[str, list[str]] = {}

    @property
    def skip_reasons(self) -> dict[str, int]:
        return {k: v for k, v in self.items() if k not in ("needed", "cached", "computed")}

    @property
    def total_skipped(self) -> int:
        return sum(self.skip_reasons.values())


def _progress(enabled: bool, total: int, description: str):
    if not enabled:
        return nullcontext(None)
    from syfis.runtime.progress import JobProgress

    return JobProgress(description, total, unit="views")


def detect(views: list[ViewKey], detector: Detector, table_path: str | Path, *, batch_size: int = 64,
           workers: int = 2, progress: bool = True, chunk_views: int = CHUNK_VIEWS,
           ctx: DistContext | None = None, only_views: bool = False) -> tuple[LandmarkTable, DetectionCounts]:
    """Make sure every view of ``views`` is in the table at ``table_path``; returns it with the counts.

    Views already in the table are never recomputed; skipped views (missing or corrupt input) are
    counted, named in ``counts.examples`` and left out of the table, so a later run retries them.
    With ``only_views`` the table read and returned holds just the rows of ``views`` (a build looks up
    ~38k views of an all-views table's 380k: 1 s and 0.2 GB less than all of them as Python rows).
    """
    table_path = Path(table_path)
    ctx = ctx or dist_context(getattr(detector, "device_option", "cpu"))
    detector.rank = ctx.rank
    detector.table_path = table_path  # where a detector may keep what it derives once (CLIP label embeddings)
    detector_id = detector.detector_id
    wanted = sorted(set(views))
    only = wanted if only_views else None

    def read() -> LandmarkTable:
        found = read_table_if_present(table_path, expected_id=detector_id, only=only)
        return found if found is not None else LandmarkTable(detector_id)

    existing = read()
    extra = detector.extra_views(wanted)
    todo = [v for v in wanted if v not in existing or v in extra]
    mine = rank_slice(todo, batch_size, ctx)

    counts: Counter = Counter()
    examples: dict[str, list[str]] = {}
    buffer: dict[ViewKey, Detection] = {}

    def flush() -> None:
        fresh = {k: v for k, v in buffer.items() if k not in existing}
        if fresh:
            write_part(table_path, detector_id, fresh, rank=ctx.rank)
        buffer.clear()

    bar = _progress(progress and ctx.is_main and bool(mine), len(mine), f"{detector.name} landmarks")
    with bar as live:
        try:
            for chunk in detector.run(mine, batch_size=batch_size, workers=workers):
                buffer.update(chunk.results)
                counts["computed"] += sum(1 for k in chunk.results if k not in existing)
                for view, reason, name in chunk.skipped:
                    counts[reason] += 1
                    names = examples.setdefault(reason, [])
                    if len(names) < EXAMPLES_PER_REASON:
                        names.append(name or view_name(view))
                if len(buffer) >= chunk_views:
                    flush()
                if live is not None:
                    live.advance(len(chunk.results) + len(chunk.skipped))
        finally:
            # Whatever finished before an interruption is kept for the next run.
            flush()

    gathered = ctx.gather((dict(counts), examples))
    ctx.barrier()
    if ctx.is_main:
        compact(table_path, detector_id)
    detector.finalize(ctx.is_main)
    ctx.barrier()
    # Nothing new on any rank: what was read (main file + parts) is the table.
    table = existing if sum(rank_counts.get("computed", 0) for rank_counts, _ in gathered) == 0 else read()

    total = DetectionCounts(needed=len(wanted), cached=sum(1 for v in wanted if v in existing), computed=0)
    for rank_counts, rank_examples in gathered:
        for key, value in rank_counts.items():
            total[key] = total.get(key, 0) + value
        for reason, names in rank_examples.items():
            total.examples.setdefault(reason, []).extend(names)
    for reason in total.examples:
        total.examples[reason] = total.examples[reason][:EXAMPLES_PER_REASON]
    return table, total
