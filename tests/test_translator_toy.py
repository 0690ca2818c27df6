"""A tiny SyFiS-format dataset + features whose landmarks are visible in the features, for translator tests.

Independent of ``syfis build`` and the sample world: every house ("scan") has viewpoints whose 36 views
each show a few object classes; a view's feature is the area-weighted sum of its classes' fixed random
vectors plus noise. Each row is a step: the target view's best distinctive class is the landmark, the
verb's category follows the target's heading relative to the agent.
"""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np

CLASSES = ["sofa", "table", "lamp", "bed", "sink", "stairs", "door", "plant", "piano", "fridge", "chair",
           "tv"]
VERBS = {
    "FORWARD": ["walk forward to", "go straight to", "head towards"],
    "LEFT": ["turn left to", "go left to", "bear left to"],
    "RIGHT": ["turn right to", "go right to", "bear right to"],
}


def _category(rel_deg: float) -> str:
    if rel_deg > 30:
        return "RIGHT"
    if rel_deg < -30:
        return "LEFT"
    return "FORWARD"


def make_toy_rows(split: str, scans: list[str], rng: random.Random, vectors: np.ndarray,
                  features: dict[str, np.ndarray], vps_per_scan: int, steps_per_vp: int,
                  short_negatives_every: int = 5) -> list[dict]:
    rows: list[dict] = []
    dim = vectors.shape[1]
    for scan in scans:
        for v in range(vps_per_scan):
            vp = f"vp{v:03d}"
            views = [rng.sample(range(len(CLASSES)), rng.randint(1, 2)) for _ in range(36)]
            areas = [[rng.uniform(0.2, 1.0) for _ in objs] for objs in views]
            feat = np.stack([sum((a * vectors[c] for c, a in zip(objs, ar, strict=True)), np.zeros(dim))
                             for objs, ar in zip(views, areas, strict=True)])
            noise = np.random.default_rng(rng.randrange(2**32)).normal(0, 0.05, feat.shape)
            features[f"{scan}_{vp}"] = feat + noise
            made = 0
            while made < steps_per_vp:
                agent_view = rng.randrange(12, 24)
                cand = rng.sample(range(12, 24), rng.randint(2, 4))
                target = rng.choice(cand)
                ranked = [c for _, c in sorted(zip(areas[target], views[target], strict=True), reverse=True)]
                others = {c for cv in cand if cv != target for c in views[cv]}
                distinctive = [c for c in ranked if c not in others]
                if not distinctive:
                    continue
                rel = ((target - agent_view) * 30 + 180) % 360 - 180
                category = _category(rel)
                verb, anchor_verb = rng.sample(VERBS[category], 2)
                landmark = CLASSES[distinctive[0]]
                pool = sorted(({CLASSES[c] for c in others} | set(rng.sample(CLASSES, 4))) - {landmark})
                n_neg = 1 if made % short_negatives_every == 0 else 3
                negs = [{"text": f"{rng.choice(VERBS[category])} {lm}", "landmark": lm,
                         "kind": rng.choice(["easy", "hard"])} for lm in rng.sample(pool, n_neg)]
                rows.append({
                    "split": split, "scan": scan, "path_id": v, "traj_id": f"{scan}_{v}_{made}",
                    "step": made, "num_steps": steps_per_vp, "viewpoint": vp,
                    "next_viewpoint": f"vp{(v + 1) % vps_per_scan:03d}",
                    "agent_view": agent_view, "target_view": target, "rel_heading_deg": float(rel),
                    "elevation_deg": 0.0, "category": category, "verb": verb, "landmark": landmark,
                    "positive": f"{verb} {landmark}", "anchor": f"{anchor_verb} {landmark}",
                    "negatives": negs,
                    "distinctive": [CLASSES[c] for c in distinctive], "hard": [], "easy": sorted(others),
                    "target_scores": [1.0], "fallback": False,
                    "candidates": [f"vp{c:03d}" for c in cand], "candidate_views": cand,
                })
                made += 1
    return rows


def write_shards(out: Path, split: str, rows: list[dict], num_shards: int = 1) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    (out / "data").mkdir(parents=True, exist_ok=True)
    for i in range(num_shards):
        part = rows[i::num_shards]
        name = f"{split}-{i:05d}-of-{num_shards:05d}.parquet"
        pq.write_table(pa.Table.from_pylist(part), out / "data" / name)


def make_toy_dataset(root: Path, *, dim: int = 32, vps_per_scan: int = 6, steps_per_vp: int = 4,
                     seed: int = 0) -> tuple[Path, Path]:
    """(dataset dir with train + val_unseen shards, HDF5 features file)."""
    from syfis.features.stores import write_hdf5_features

    rng = random.Random(seed)
    vectors = np.random.default_rng(seed).normal(0, 1, (len(CLASSES), dim)).astype(np.float32)
    features: dict[str, np.ndarray] = {}
    out = root / "syfis"
    write_shards(out, "train", make_toy_rows("train", ["houseA", "houseB", "houseC"], rng, vectors, features,
                                             vps_per_scan, steps_per_vp), num_shards=2)
    write_shards(out, "val_unseen", make_toy_rows("val_unseen", ["houseZ"], rng, vectors, features,
                                                  vps_per_scan, steps_per_vp))
    feats = root / "features.h5"
    write_hdf5_features(feats, {k: v.astype(np.float32) for k, v in features.items()})
    return out, feats


def test_toy_rows_follow_the_syfis_contract(tmp_path):
    out, feats = make_toy_dataset(tmp_path)
    import pyarrow.parquet as pq

    table = pq.read_table(out / "data" / "train-00000-of-00002.parquet")
    for row in table.to_pylist():
        assert row["positive"] == f"{row['verb']} {row['landmark']}"
        assert row["anchor"].endswith(row["landmark"]) and row["anchor"] != row["positive"]
        assert row["target_view"] in row["candidate_views"]
        assert 1 <= len(row["negatives"]) <= 3
