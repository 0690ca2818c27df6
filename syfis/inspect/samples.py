"""Deterministic samples of built steps, and the word-mention analysis of the HTML report.

A sample is the N rows with the smallest blake2b key of (seed, split, traj_id, step): the same seed gives
the same steps whatever the shard layout, and a filter keeps the order of the rows it keeps.
"""

from __future__ import annotations

from typing import Any

from syfis.runtime.determinism import stable_seed


def sample_order(table, seed: int) -> list[int]:
    """Row numbers of ``table`` in sampling order."""
    splits = table.column("split").to_pylist()
    trajs = table.column("traj_id").to_pylist()
    steps = table.column("step").to_pylist()
    keys = [
        stable_seed("inspect-sample", seed, s, t, k) for s, t, k in zip(splits, trajs, steps, strict=True)
    ]
    return sorted(range(table.num_rows), key=keys.__getitem__)


def sample_rows(table, n: int, seed: int = 0, viewpoint: str | None = None) -> list[dict[str, Any]]:
    """N rows as dicts, in sampling order; with ``viewpoint``, a step at that viewpoint comes first."""
    if n <= 0 or table.num_rows == 0:
        return []
    order = sample_order(table, seed)
    if viewpoint is not None:
        viewpoints = table.column("viewpoint").to_pylist()
        first = next((r for r in order if viewpoints[r] == viewpoint), None)
        if first is not None:
            order = [first] + [r for r in order if r != first]
    chosen = order[:n]
    import pyarrow as pa

    return table.take(pa.array(chosen, type=pa.int64())).to_pylist()


def mention_analysis(table, mask, word: str, top: int = 15) -> dict[str, Any]:
    """Which positive landmarks SyFiS produced on steps whose instruction mentions ``word``, how often.

    ``mask`` marks the steps whose instruction mentions the word (:func:`context.rows_mentioning`).
    ``lift`` compares a landmark's share on these steps with its share on all steps: above 1, the
    instruction's word and the landmark go together more than chance.
    """
    import pyarrow as pa
    import pyarrow.compute as pc

    hits = table.filter(pa.array(mask))
    n_all, n_hit = table.num_rows, hits.num_rows
    out: dict[str, Any] = {
        "word": word,
        "steps": n_hit,
        "steps_share": round(n_hit / n_all, 6) if n_all else 0.0,
        "trajectories": len(
            set(zip(hits.column("split").to_pylist(), hits.column("traj_id").to_pylist(), strict=True))
        ),
        "landmarks": [],
    }
    if not n_hit:
        return out
    overall = dict(
        zip(
            *(pc.value_counts(table.column("landmark")).field(f).to_pylist() for f in ("values", "counts")),
            strict=True,
        )
    )
    counted = pc.value_counts(hits.column("landmark"))
    pairs = sorted(
        zip(counted.field("values").to_pylist(), counted.field("counts").to_pylist(), strict=True),
        key=lambda p: (-p[1], p[0]),
    )
    pattern_word = word.strip().lower()
    out["landmark_is_word"] = sum(c for v, c in pairs if v is not None and v.lower() == pattern_word)
    out["landmark_is_word_share"] = round(out["landmark_is_word"] / n_hit, 6)
    out["distinct_landmarks"] = len(pairs)
    for value, count in pairs[:top]:
        share = count / n_hit
        base = overall.get(value, 0) / n_all
        out["landmarks"].append(
            {
                "landmark": value,
                "steps": count,
                "share": round(share, 6),
                "lift": round(share / base, 4) if base else None,
            }
        )
    return out
