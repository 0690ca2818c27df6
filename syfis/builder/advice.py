"""What a finished build's counts say to the user in one line each: a split whose rows fall below a share
of its steps, a default-rule split whose rows mostly name no landmark, and every reason trajectories were
left out (docs/build.md, "Skips").

The counts are those of the split's ``meta/info.json`` entry; the CLI prints the lines (or, with
``--strict`` / ``--min-rows``, fails on the low yield).
"""

from __future__ import annotations

# Below this share of steps a build is probably not what was meant. CLIP labels every view it is given,
# so nearly every step becomes a row; REVERIE's boxes leave ~77 % of R2R target views empty (docs/build.md:
# 21-26 % of steps become rows), so the annotations detector gets a lower bar.
MIN_ROW_SHARE = {"clip": 0.5, "annotations": 0.1}
DEFAULT_MIN_ROW_SHARE = 0.5
# The default rule writes every step, so a missing landmark table shows as motion-only rows, not as few
# rows. On real R2R val_unseen with REVERIE's boxes 893 of 4,671 rows (19 %) are motion-only; above half,
# the landmark source is probably missing most views.
MAX_MOTION_ONLY_SHARE = 0.5

# What to do about each drop reason, in the words of the options that change it.
FIXES = {
    "target_view_not_detected": "the landmark table has no labels for these target views: give --views "
    "(or --image-embeddings) every view of the split's viewpoints, or --annotations for every scan",
    "candidate_view_not_detected": "the landmark table lacks some candidate views: give --views (or "
    "--image-embeddings) every view of the split's viewpoints",
    "target_view_has_no_landmarks": "the detector finds no landmark in these target views: with clip, "
    "check --vocab and --top-k; with annotations this is REVERIE's coverage",
    "no_distinctive_landmark": "pass --no-distinctive top1 to keep these steps as fallback rows",
    "category_has_no_phrases": "give --phrases a phrase for every motion category",
    "unknown_scan": "the data dir has no connectivity graph for these scans: add "
    "connectivity/<scan>_connectivity.json, or pass the --data-dir the trajectories were made on",
    "unknown_viewpoint": "the scan's graph does not include these viewpoints: pass the --data-dir the "
    "trajectories were made on",
    "path_of_length_1": "these records hold a start viewpoint only (e.g. the R2R test split)",
    "target_not_among_candidates": "a move goes to a viewpoint that is not a neighbour in the graph",
    "duplicate_traj_id": "a later record reuses an id; the first one is kept",
}


def min_row_share(entry: dict) -> float:
    """The default share of steps a build of this entry's detector should turn into rows."""
    detector = (entry.get("detector_id") or {}).get("detector") or entry.get("config", {}).get("detector")
    return MIN_ROW_SHARE.get(str(detector), DEFAULT_MIN_ROW_SHARE)


def main_drop(entry: dict) -> tuple[str, int] | None:
    """The reason that left out the most steps (a trajectory reason counts the trajectories)."""
    reasons = {**entry.get("dropped_steps", {}),
               **{f"trajectory {k}": v for k, v in entry.get("dropped_trajectories", {}).items()}}
    if not reasons:
        return None
    return max(reasons.items(), key=lambda kv: (kv[1], kv[0]))


def low_yield(entry: dict, split: str, share: float | None = None,
              min_rows: int = 0) -> tuple[str, bool] | None:
    """(the line, whether ``min_rows`` was missed) when the split has fewer rows than ``share`` of its
    steps (default :func:`min_row_share`) or than ``min_rows``; None when it has enough."""
    rows, steps = int(entry.get("rows") or 0), int(entry.get("steps") or 0)
    share = min_row_share(entry) if share is None else share
    below_rows = rows < min_rows
    if not below_rows and (steps == 0 or rows >= share * steps):
        return None
    got = f"{rows / steps:.1%}" if steps else "no steps"
    line = f"split {split} has {rows:,} rows from {steps:,} steps ({got}"
    line += f"; --min-rows {min_rows:,})" if below_rows else f", below {share:.0%})"
    drop = main_drop(entry)
    if drop is not None:
        reason, n = drop
        line += f"; most left out: {reason}: {n:,}"
        fix = FIXES.get(reason.removeprefix("trajectory "))
        if fix:
            line += f" — {fix}"
    return line, below_rows


def mostly_motion_only(entry: dict, split: str) -> str | None:
    """The line for a split (default rule) more than :data:`MAX_MOTION_ONLY_SHARE` of whose rows are
    ``motion_only`` (no landmark named), with the main reason and its fix; None otherwise."""
    rows, motion = int(entry.get("rows") or 0), int((entry.get("tiers") or {}).get("motion_only", 0))
    if rows == 0 or motion <= MAX_MOTION_ONLY_SHARE * rows:
        return None
    line = (f"split {split}: {motion:,} of its {rows:,} rows ({motion / rows:.1%}, above "
            f"{MAX_MOTION_ONLY_SHARE:.0%}) name no landmark (tier motion_only)")
    reasons = entry.get("motion_only_reasons") or {}
    if reasons:
        reason, n = max(reasons.items(), key=lambda kv: (kv[1], kv[0]))
        line += f"; most: {reason}: {n:,}"
        if reason in FIXES:
            line += f" — {FIXES[reason]}"
    return line


def trajectory_warnings(entry: dict, split: str) -> list[str]:
    """One line per reason trajectories were left out, with examples and what to do."""
    lines = []
    examples = entry.get("drop_examples", {})
    for reason, n in sorted(entry.get("dropped_trajectories", {}).items(), key=lambda kv: -kv[1]):
        shown = examples.get(reason)  # the first one met, as info.json's drop_examples keeps it
        shown = ", ".join(map(str, shown[:3])) if isinstance(shown, list) else shown
        eg = f" (e.g. {shown})" if shown else ""
        fix = FIXES.get(reason)
        lines.append(f"{n:,} trajectories of split {split} left out: {reason}{eg}"
                     + (f" — {fix}" if fix else ""))
    return lines
