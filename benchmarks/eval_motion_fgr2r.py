"""Agreement of the move-category rules with FG-R2R val_seen, and the θh / θe sweep behind the defaults.

    python benchmarks/eval_motion_fgr2r.py [--data-dir ../shared/data] [--png-dir DIR]
        [--out benchmarks/results/motion_agreement.json]

Writes, for the reference rule, the paper rule at the defaults and the goal rule at the defaults, the
first-move and any-move accuracy, per-class and macro recall and 6×6 confusion matrices; plus the
first-move accuracy / macro recall of the paper rule over a grid of θh and θe.
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

from syfis.datadir import DataDir
from syfis.episodes import read_fgr2r
from syfis.motion import MotionRule
from syfis.motion.agreement import evaluate_agreement
from syfis.motion.vocab import file_sha256, write_text_atomic

REPO = Path(__file__).resolve().parents[1]
THETA_H_GRID = (15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0)
THETA_E_GRID = (3.0, 5.0, 7.5, 10.0, 12.5, 15.0, 20.0, 25.0, 30.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", type=Path, default=REPO.parent / "shared" / "data")
    parser.add_argument("--split", default="val_seen")
    parser.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results" / "motion_agreement.json")
    parser.add_argument("--png-dir", type=Path, default=None, help="also write one heatmap PNG per rule")
    args = parser.parse_args()

    data = DataDir.open(args.data_dir)
    path = data.fgr2r_file(args.split)
    episodes, skipped = read_fgr2r(path)
    graphs = data.graphs()

    def score(rule: MotionRule) -> dict:
        return evaluate_agreement(episodes, graphs, rule, skipped).to_dict()

    defaults = MotionRule()
    rules = {
        "reference": MotionRule("reference"),
        "paper": defaults,
        "goal": MotionRule("goal", defaults.theta_h_deg, defaults.theta_e_deg),
    }
    results = {name: score(rule) for name, rule in rules.items()}
    sweep = []
    for theta_h in THETA_H_GRID:
        for theta_e in THETA_E_GRID:
            first = score(MotionRule("paper", theta_h, theta_e))["first_move"]
            sweep.append({"theta_h_deg": theta_h, "theta_e_deg": theta_e,
                          "accuracy": round(first["accuracy"], 4),
                          "macro_recall": round(first["macro_recall"], 4)})
    report = {
        "benchmark": "motion_agreement",
        "file": path.name,
        "sha256": file_sha256(path),
        "python": platform.python_version(),
        "skipped": [str(p.reason) + " @ " + p.record for p in skipped],
        "rules": results,
        "paper_rule_sweep_first_move": sweep,
    }
    write_text_atomic(json.dumps(report, indent=1) + "\n", args.out)
    for name, r in results.items():
        f, a = r["first_move"], r["any_move"]
        print(f"{name:9s} first move acc {f['accuracy']:.3f} macro {f['macro_recall']:.3f} | "
              f"any move acc {a['accuracy']:.3f} macro {a['macro_recall']:.3f}")
    best = max(sweep, key=lambda s: (s["macro_recall"], s["accuracy"]))
    print(f"best paper-rule macro recall on the grid: {best}")
    if args.png_dir is not None:
        from syfis.motion.plot import save_confusion_png

        for name, r in results.items():
            save_confusion_png(r, args.png_dir / f"motion_confusion_{name}.png")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
