"""Tiny SyFiS datasets written by hand in the issue-#5 schema, for the inspect tests.

Every value is chosen so the tests know the right answer independently: the counts below are
derived from the generator's rules, not by running the code under test.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

PHRASES = {
    "FORWARD": ["go forward", "walk ahead"],
    "LEFT": ["turn left", "veer left"],
    "RIGHT": ["turn right", "veer right"],
    "UP": ["go up", "walk up"],
    "DOWN": ["go down", "walk down"],
    "STOP": ["stop at", "wait at"],
}
MOVES = ["FORWARD", "LEFT", "RIGHT", "UP", "DOWN"]


def instructions_of(t: int) -> list[str]:
    """Trajectory t's three instructions; even trajectories mention the kitchen."""
    first = "Walk into the kitchen and stop by the oven." if t % 2 == 0 else "Go up the stairs and wait."
    return [first, f"Instruction two of path {100 + t}.", "Third one."]


def fake_rows(
    split: str, num_trajs: int, scan: str = "scanA", viewpoint_zero: str | None = None
) -> list[dict]:
    """Rows of ``num_trajs`` trajectories of 4 steps (3 moves + STOP).

    Rules: step k of trajectory t moves with category MOVES[(t + k) % 5]; the last step is STOP.
    Every step whose (t + k) is divisible by 4 is a fallback step (no distinctive landmark, landmark
    "wall", 2 easy negatives); every other step has distinctive [oven, sink], landmark "oven",
    one hard ("wall") and two easy negatives ("bed", "chair").
    """
    rows = []
    for t in range(num_trajs):
        path_id = str(100 + t)
        num_steps = 4
        for k in range(num_steps):
            category = "STOP" if k == num_steps - 1 else MOVES[(t + k) % 5]
            verb, other = PHRASES[category]
            fallback = (t + k) % 4 == 0
            target_view = (7 * t + 5 * k) % 36
            vp = viewpoint_zero if (viewpoint_zero and t == 0 and k == 0) else f"vp{t}_{k}"
            next_vp = None if category == "STOP" else f"vp{t}_{k + 1}"
            others = [f"x{t}_{k}_a", f"x{t}_{k}_b"]
            candidates = ([next_vp] if next_vp else []) + others
            candidate_views = ([target_view] if next_vp else []) + [
                (target_view + 3) % 36,
                (target_view + 6) % 36,
            ]
            if fallback:
                distinctive, hard, landmark = [], ["wall"], "wall"
                negatives = [
                    {"text": f"{verb} bed", "landmark": "bed", "kind": "easy"},
                    {"text": f"{other} chair", "landmark": "chair", "kind": "easy"},
                ]
                target_labels, target_scores = ["wall"], [0.4]
            else:
                distinctive, hard, landmark = ["oven", "sink"], ["wall"], "oven"
                negatives = [
                    {"text": f"{other} wall", "landmark": "wall", "kind": "hard"},
                    {"text": f"{verb} bed", "landmark": "bed", "kind": "easy"},
                    {"text": f"{other} chair", "landmark": "chair", "kind": "easy"},
                ]
                target_labels, target_scores = ["oven", "sink", "wall"], [0.3, 0.2, 0.1]
            rows.append(
                {
                    "split": split,
                    "scan": scan,
                    "path_id": path_id,
                    "traj_id": path_id,
                    "step": k,
                    "num_steps": num_steps,
                    "viewpoint": vp,
                    "next_viewpoint": next_vp,
                    "agent_view": 12 + (k % 12),
                    "target_view": target_view,
                    "rel_heading_deg": float(30 * (k - 1)),
                    "elevation_deg": 0.0,
                    "category": category,
                    "verb": verb,
                    "landmark": landmark,
                    "positive": f"{verb} {landmark}",
                    "anchor": f"{other} {landmark}",
                    "negatives": negatives,
                    "num_negatives": len(negatives),
                    "distinctive": distinctive,
                    "hard": hard,
                    "easy": ["bed", "chair"],
                    "target_labels": target_labels,
                    "target_scores": target_scores,
                    "fallback": fallback,
                    "candidates": candidates,
                    "candidate_views": candidate_views,
                    "instructions": instructions_of(t),
                }
            )
    return rows


def rows_schema():
    import pyarrow as pa

    negative = pa.struct([("text", pa.string()), ("landmark", pa.string()), ("kind", pa.string())])
    return pa.schema(
        [
            ("split", pa.string()),
            ("scan", pa.string()),
            ("path_id", pa.string()),
            ("traj_id", pa.string()),
            ("step", pa.int16()),
            ("num_steps", pa.int16()),
            ("viewpoint", pa.string()),
            ("next_viewpoint", pa.string()),
            ("agent_view", pa.int8()),
            ("target_view", pa.int8()),
            ("rel_heading_deg", pa.float32()),
            ("elevation_deg", pa.float32()),
            ("category", pa.string()),
            ("verb", pa.string()),
            ("landmark", pa.string()),
            ("positive", pa.string()),
            ("anchor", pa.string()),
            ("negatives", pa.list_(negative)),
            ("num_negatives", pa.int8()),
            ("distinctive", pa.list_(pa.string())),
            ("hard", pa.list_(pa.string())),
            ("easy", pa.list_(pa.string())),
            ("target_labels", pa.list_(pa.string())),
            ("target_scores", pa.list_(pa.float32())),
            ("fallback", pa.bool_()),
            ("candidates", pa.list_(pa.string())),
            ("candidate_views", pa.list_(pa.int8())),
            ("instructions", pa.list_(pa.string())),
        ]
    )


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_shard(path: Path, rows: list[dict]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.Table.from_pylist(rows, schema=rows_schema()), path, compression="zstd")


def write_info(
    out: Path, shards: dict[str, list[tuple[str, list[dict]]]], data_dir: Path | None = None
) -> None:
    """meta/info.json with the keys `syfis build` writes (syfis.builder.pipeline.run_build)."""
    from collections import Counter

    splits = {}
    for split, files in shards.items():
        rows = [r for _, part in files for r in part]
        splits[split] = {
            "complete": True,
            "num_shards": len(files),
            "rows": len(rows),
            "categories": dict(Counter(r["category"] for r in rows)),
            "dropped_steps": {"target_view_has_no_landmarks": 2},
            "dropped_trajectories": {},
            "fallback_rows": sum(r["fallback"] for r in rows),
            "rows_by_num_negatives": {
                str(k): v for k, v in Counter(len(r["negatives"]) for r in rows).items()
            },
            "config": {
                "split": split,
                "negatives": 3,
                "hard_negatives": 1,
                "template": "{verb} {landmark}",
                "data_dir": str(data_dir) if data_dir else None,
            },
            "detector_id": {"detector": "annotations"},
            "shards": [
                {
                    "file": name,
                    "rows": len(part),
                    "bytes": (out / "data" / name).stat().st_size,
                    "sha256": sha256(out / "data" / name),
                }
                for name, part in files
            ],
        }
    info = {
        "format": "syfis.info/1",
        "schema_version": "syfis.dataset/1",
        "columns": {f.name: str(f.type) for f in rows_schema()},
        "splits": splits,
        "rows": {split: entry["rows"] for split, entry in splits.items()},
    }
    (out / "meta").mkdir(parents=True, exist_ok=True)
    (out / "meta" / "info.json").write_text(json.dumps(info, indent=2))


def write_fake_dataset(
    out: Path,
    layout: dict[str, tuple[int, int]] | None = None,
    viewpoint_zero: str | None = None,
    scan: str = "scanA",
    data_dir: Path | None = None,
) -> Path:
    """``layout``: split → (trajectories, shards). Rows are dealt to shards by trajectory."""
    layout = layout or {"train": (10, 2), "val_seen": (5, 1)}
    (out / "data").mkdir(parents=True, exist_ok=True)
    written: dict[str, list[tuple[str, list[dict]]]] = {}
    for split, (trajs, num_shards) in layout.items():
        rows = fake_rows(split, trajs, scan=scan, viewpoint_zero=viewpoint_zero if split == "train" else None)
        for i in range(num_shards):
            part = [r for r in rows if int(r["traj_id"]) % num_shards == i]
            name = f"{split}-{i:05d}-of-{num_shards:05d}.parquet"
            write_shard(out / "data" / name, part)
            written.setdefault(split, []).append((name, part))
    write_info(out, written, data_dir)
    (out / "README.md").write_text("# fake SyFiS\n")
    return out


def write_fake_r2r(root: Path, split: str, num_trajs: int, scan: str = "scanA") -> Path:
    """An R2R file whose path ids match :func:`fake_rows`; even trajectories mention the kitchen."""
    (root / "r2r").mkdir(parents=True, exist_ok=True)
    (root / "connectivity").mkdir(parents=True, exist_ok=True)
    episodes = []
    for t in range(num_trajs):
        episodes.append(
            {
                "scan": scan,
                "path_id": 100 + t,
                "path": [f"vp{t}_{k}" for k in range(4)],
                "heading": 0.0,
                "distance": 3.0,
                "instructions": instructions_of(t),
            }
        )
    (root / "r2r" / f"R2R_{split}.json").write_text(json.dumps(episodes))
    return root
