"""The numbers of `syfis inspect`: column operations over a pyarrow Table (no per-row Python).

:func:`summarize` returns a plain JSON-ready dict; the console table, ``--json`` and the HTML report
all show this same dict.
"""

from __future__ import annotations

from typing import Any

# docs/design.md §3: the motion categories, in the order tables and charts list them.
CATEGORIES = ("FORWARD", "LEFT", "RIGHT", "UP", "DOWN", "STOP")
NEGATIVE_KINDS = ("hard", "easy")
LANDMARK_SETS = ("distinctive", "hard", "easy")
SUMMARY_COLUMNS = [
    "split",
    "traj_id",
    "scan",
    "step",
    "category",
    "fallback",
    "negatives",
    "landmark",
    "verb",
    "distinctive",
    "hard",
    "easy",
    "tier",
]


def _counts(array) -> dict[str, int]:
    """Value counts of a pyarrow array, most frequent first (ties by value), nulls as "<null>"."""
    import pyarrow.compute as pc

    counted = pc.value_counts(array)
    values = counted.field("values").to_pylist()
    counts = counted.field("counts").to_pylist()
    pairs = sorted(
        zip(["<null>" if v is None else str(v) for v in values], counts, strict=True),
        key=lambda p: (-p[1], p[0]),
    )
    return dict(pairs)


def _top(array, n: int) -> list[list[Any]]:
    if len(array) == 0:
        return []
    return [[k, v] for k, v in list(_counts(array).items())[:n]]


def _list_lengths(column):
    import pyarrow.compute as pc

    return pc.list_value_length(column).fill_null(0).to_numpy(zero_copy_only=False)


def _size_stats(lengths) -> dict[str, float | int]:
    import numpy as np

    if len(lengths) == 0:
        return {"mean": 0.0, "median": 0.0, "max": 0, "empty_rows": 0, "empty_share": 0.0}
    return {
        "mean": round(float(np.mean(lengths)), 4),
        "median": float(np.median(lengths)),
        "max": int(np.max(lengths)),
        "empty_rows": int(np.sum(lengths == 0)),
        "empty_share": round(float(np.mean(lengths == 0)), 6),
    }


def _tier_rank(tier: str) -> tuple[int, str]:
    from syfis.dataset import LANDMARK_TIERS

    return (LANDMARK_TIERS.index(tier), "") if tier in LANDMARK_TIERS else (len(LANDMARK_TIERS), tier)


def summarize(table, top: int = 15, drop_reasons: dict | None = None) -> dict[str, Any]:
    """Rows, trajectories, categories, fallback, negatives, frequent landmarks/verbs and set sizes."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.compute as pc

    n = table.num_rows
    names = set(table.column_names)
    out: dict[str, Any] = {"rows": n}

    splits: dict[str, dict[str, int]] = {}
    if "split" in names:
        keys = ["split", "traj_id"] if "traj_id" in names else ["split"]
        per_split = table.select(keys).group_by(keys).aggregate([]) if "traj_id" in names else None
        for split, rows in _counts(table.column("split")).items():
            splits[split] = {"rows": rows}
        if per_split is not None:
            for split, trajs in _counts(per_split.column("split")).items():
                splits[split]["trajectories"] = trajs
        out["splits"] = dict(sorted(splits.items()))
    if "traj_id" in names:
        keys = ["split", "traj_id"] if "split" in names else ["traj_id"]
        trajectories = table.select(keys).group_by(keys).aggregate([]).num_rows
        out["trajectories"] = trajectories
        out["rows_per_trajectory"] = round(n / trajectories, 4) if trajectories else 0.0
    if "scan" in names:
        out["scans"] = len(pc.unique(table.column("scan")))

    if "category" in names:
        counted = _counts(table.column("category"))
        ordered = {c: counted.pop(c, 0) for c in CATEGORIES}
        ordered.update(counted)  # unknown categories stay visible (validate flags them)
        out["categories"] = ordered
        out["category_share"] = {c: round(k / n, 6) if n else 0.0 for c, k in ordered.items()}

    if "fallback" in names:
        fallback = int(pc.sum(pc.cast(table.column("fallback").fill_null(False), pa.int64())).as_py() or 0)
        out["fallback"] = {"rows": fallback, "rate": round(fallback / n, 6) if n else 0.0}

    if "tier" in names:  # --landmark-rule default: where each row's landmark came from
        tiers = _counts(table.column("tier"))
        out["tiers"] = {t: tiers[t] for t in sorted(tiers, key=_tier_rank)}
        out["tier_share"] = {t: round(k / n, 6) if n else 0.0 for t, k in out["tiers"].items()}

    if "negatives" in names:
        negatives = table.column("negatives").combine_chunks()
        lengths = _list_lengths(negatives)
        hist = np.bincount(lengths.astype(np.int64)) if n else np.zeros(0, dtype=np.int64)
        kinds = pc.struct_field(pc.list_flatten(negatives), "kind")
        kind_counts = _counts(kinds) if len(kinds) else {}
        by_kind = {k: {"total": kind_counts.pop(k, 0)} for k in NEGATIVE_KINDS}
        by_kind.update({k: {"total": v} for k, v in kind_counts.items()})
        for entry in by_kind.values():
            entry["per_row"] = round(entry["total"] / n, 4) if n else 0.0
        out["negatives"] = {
            "per_row_mean": round(float(np.mean(lengths)), 4) if n else 0.0,
            "per_row_histogram": {str(i): int(c) for i, c in enumerate(hist) if c},
            "by_kind": by_kind,
        }

    if "landmark" in names:
        out["top_landmarks"] = _top(table.column("landmark"), top)
        out["distinct_landmarks"] = len(pc.unique(table.column("landmark")))
    if "verb" in names:
        out["top_verbs"] = _top(table.column("verb"), top)
        out["distinct_verbs"] = len(pc.unique(table.column("verb")))
    if "distinctive" in names:
        out["top_distinctive"] = _top(pc.list_flatten(table.column("distinctive").combine_chunks()), top)

    sets = {}
    for name in LANDMARK_SETS:
        if name in names:
            sets[name] = _size_stats(_list_lengths(table.column(name).combine_chunks()))
    if sets:
        out["landmark_sets"] = sets
    if drop_reasons:
        out["drop_reasons"] = drop_reasons
    return out
