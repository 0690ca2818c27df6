"""The landmark ceiling of the default and the ablation sample world (issue 18, docs/sample_world.md).

For each world and split, the share of moves the motion category alone decides, the share a perfect
detector on the features decides (the landmark the instruction names, ranked by the features' own
class / room vectors among the candidates), both together, and their chance levels
(:mod:`syfis.sample.ceiling`). Each world is built with features into a temporary folder (or read from
``--default-world`` / ``--ablation-world``); the build's CPU time is recorded too. Writes
``benchmarks/results/landmark_ceiling.json``.

    python benchmarks/landmark_ceiling.py
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
SPLITS = ("train", "val_unseen")


def _cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _world(preset: str, given: Path | None, tmp: Path) -> tuple[Path, dict | None]:
    """The world's folder, and its build cost when built here."""
    from syfis.sample import build_sample_world

    if given is not None:
        return given, None
    wall, cpu = time.perf_counter(), _cpu()
    root = build_sample_world(tmp / preset, preset=preset, features=True).root
    return root, {"wall_s": round(time.perf_counter() - wall, 1), "cpu_s": round(_cpu() - cpu, 1)}


def _counts(root: Path) -> dict:
    from syfis.data.datadir import DataDir

    data = DataDir.open(root)
    out = {}
    for split in ("train", "val_seen", "val_unseen", "test"):
        records = json.loads(data.r2r_file(split).read_text(encoding="utf-8"))
        out[split] = {
            "houses": len({r["scan"] for r in records}),
            "paths": len(records),
            "instructions": sum(len(r["instructions"]) for r in records),
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--default-world", type=Path, help="an existing default world built with features")
    parser.add_argument("--ablation-world", type=Path, help="an existing ablation world built with features")
    parser.add_argument("--out", type=Path, default=RESULTS / "landmark_ceiling.json")
    args = parser.parse_args()
    from syfis.sample.ceiling import landmark_ceiling

    worlds = {}
    with tempfile.TemporaryDirectory() as tmp:
        for preset, given in (("default", args.default_world), ("ablation", args.ablation_world)):
            root, build = _world(preset, given, Path(tmp))
            wall, cpu = time.perf_counter(), _cpu()
            shares = landmark_ceiling(root, SPLITS)
            cost = {"wall_s": round(time.perf_counter() - wall, 1), "cpu_s": round(_cpu() - cpu, 1)}
            worlds[preset] = {
                "counts": _counts(root), "build": build, "ceiling": shares, "ceiling_cost": cost,
            }
            print(preset, json.dumps(shares))
    result = {
        "benchmark": "landmark ceiling of the sample worlds (syfis.sample.ceiling)",
        "definitions": {
            "motion": "the target's move category (paper rule) is no other candidate's",
            "detector": "the instruction names a landmark for the move and the target's pointId view feature "
            "scores highest of all candidates on that landmark's class / room vector",
            "chance": "mean 1 / candidates",
            "both": "motion, or the detector picks the target among the candidates of its category",
            "both_chance": "1 where motion decides, else 1 / candidates of the target's category",
            "ambiguous_decided": "of the moves motion does not decide, the share 'both' decides",
        },
        "machine": {
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "load_avg_1m": round(os.getloadavg()[0], 2),
            "note": "wall times on a loaded shared machine; compare CPU seconds",
        },
        "worlds": worlds,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
