"""Agreement of the move-category rules with FG-R2R val_seen, and the θh / θe sweep behind the defaults.

    python benchmarks/eval_motion_fgr2r.py [--data-dir ../shared/data] [--png-dir DIR]
        [--out benchmarks/results/motion_agreement.json]

Writes, for every rule (reference, paper, goal, spoken; θh / θe at the defaults) and both labellers
(``rules``: first-clause, the default; ``rules_first_word``: the earlier first-word labeller), the
first-move and any-move accuracy, per-class and macro recall and 6×6 confusion matrices; the same
first-move figures on two halves of val_seen split by scan (a check that a rule's lead is not one
house's doing); and the first-move accuracy / macro recall of the paper rule over a grid of θh and θe
(first-word labeller, as when the defaults were chosen).
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

from syfis.data.datadir import DataDir
from syfis.io.atomicfile import write_text_atomic
from syfis.io.hashing import sha256_file
from syfis.motion import RULES, MotionRule
from syfis.motion.agreement import DEFAULT_LABELLER, evaluate_agreement
from syfis.world.episodes import read_fgr2r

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

    def score(rule: MotionRule, labeller: str = DEFAULT_LABELLER) -> dict:
        return evaluate_agreement(episodes, graphs, rule, skipped, labeller=labeller).to_dict()

    defaults = MotionRule()
    rules = {name: MotionRule(name, defaults.theta_h_deg, defaults.theta_e_deg) for name in RULES}
    results = {name: score(rule) for name, rule in rules.items()}
    first_word = {name: score(rule, "first-word") for name, rule in rules.items()}
    scans = sorted({ep.scan for ep in episodes})
    halves = {}
    for half, keep in (("scans_even", set(scans[0::2])), ("scans_odd", set(scans[1::2]))):
        part = [ep for ep in episodes if ep.scan in keep]
        halves[half] = {"scans": len(keep), "episodes": len(part)}
        for name, rule in rules.items():
            first = evaluate_agreement(part, graphs, rule).to_dict()["first_move"]
            halves[half][name] = {"accuracy": round(first["accuracy"], 4),
                                  "macro_recall": round(first["macro_recall"], 4)}
    sweep = []
    for theta_h in THETA_H_GRID:
        for theta_e in THETA_E_GRID:
            first = score(MotionRule("paper", theta_h, theta_e), "first-word")["first_move"]
            sweep.append({"theta_h_deg": theta_h, "theta_e_deg": theta_e,
                          "accuracy": round(first["accuracy"], 4),
                          "macro_recall": round(first["macro_recall"], 4)})
    report = {
        "benchmark": "motion_agreement",
        "file": path.name,
        "sha256": sha256_file(path),
        "python": platform.python_version(),
        "skipped": [str(p.reason) + " @ " + p.record for p in skipped],
        "rules": results,
        "rules_first_word": first_word,
        "halves_first_move": halves,
        "paper_rule_sweep_first_move": sweep,
    }
    write_text_atomic(json.dumps(report, indent=1) + "\n", args.out)
    for labels, table in (("first-clause", results), ("first-word", first_word)):
        for name, r in table.items():
            f, a = r["first_move"], r["any_move"]
            print(f"{labels:12s} {name:9s} first move acc {f['accuracy']:.3f} "
                  f"macro {f['macro_recall']:.3f} | "
                  f"any move acc {a['accuracy']:.3f} macro {a['macro_recall']:.3f}")
    print(json.dumps(halves))
    best = max(sweep, key=lambda s: (s["macro_recall"], s["accuracy"]))
    print(f"best paper-rule macro recall on the grid: {best}")
    if args.png_dir is not None:
        from syfis.motion.plot import save_confusion_png

        for name, r in results.items():
            save_confusion_png(r, args.png_dir / f"motion_confusion_{name}.png")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
