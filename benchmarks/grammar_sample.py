"""A seeded random sample of built rows, for judging by hand whether the sub-instructions are English.

    syfis build --split train --out /tmp/sample                       # the sample world
    syfis build --split val_seen --data-dir ../shared/data --detector annotations --out /tmp/real
    python benchmarks/grammar_sample.py /tmp/sample /tmp/real --rows 100 \
        --out benchmarks/results/grammar_sample.tsv

Takes ``--rows`` rows from each output folder (all splits it holds), seeded, and writes one TSV line
per row: where it comes from, its category, motion indicator, landmark, positive and anchor, plus
empty columns (``positive_ok``, ``anchor_ok``, ``note``) for the judge. The judged copy lives beside it
(``grammar_judged.tsv``, with a ``sensible`` column: does the phrase fit that landmark) and
``grammar_summary.json`` is made from it by ``--summarise benchmarks/results/grammar_judged.tsv``.
"""

from __future__ import annotations

import argparse
import csv
import json
import random
from pathlib import Path

import pyarrow.parquet as pq

COLUMNS = ("source", "split", "traj_id", "step", "category", "verb", "landmark", "positive", "anchor")


def sample_rows(folder: Path, rows: int, seed: int) -> list[dict]:
    shards = sorted((folder / "data").glob("*.parquet"))
    if not shards:
        raise SystemExit(f"{folder}: no data/*.parquet shards; build into it first")
    table = pq.read_table(shards, columns=list(COLUMNS[1:]))
    picked = sorted(random.Random(seed).sample(range(table.num_rows), min(rows, table.num_rows)))
    out = []
    for r in table.take(picked).to_pylist():
        out.append({"source": folder.name, **r})
    return out


def summarise(judged: Path) -> dict:
    with judged.open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    verdicts = {"positive": [r["positive_ok"] for r in rows],
                "anchor": [r["anchor_ok"] for r in rows if r["anchor"]]}
    summary = {"rows": len(rows), "file": judged.name}
    for what, marks in verdicts.items():
        bad = [m for m in marks if m != "yes"]
        summary[what] = {"judged": len(marks), "grammatical": len(marks) - len(bad),
                         "share": round((len(marks) - len(bad)) / max(len(marks), 1), 4)}
    if rows and "sensible" in rows[0]:
        fits = sum(r["sensible"] == "yes" for r in rows)
        summary["positive_fits_landmark"] = {"judged": len(rows), "yes": fits,
                                             "share": round(fits / len(rows), 4)}
        summary["does_not_fit"] = [r["positive"] for r in rows if r["sensible"] != "yes"]
    summary["ungrammatical"] = [{"positive": r["positive"], "anchor": r["anchor"], "note": r.get("note", "")}
                                for r in rows if r["positive_ok"] != "yes" or (r["anchor"] and
                                                                              r["anchor_ok"] != "yes")]
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="*", type=Path)
    parser.add_argument("--rows", type=int, default=100, help="rows per folder")
    parser.add_argument("--seed", type=int, default=13)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/grammar_sample.tsv"))
    parser.add_argument("--summarise", type=Path, default=None, help="a judged TSV -> grammar_summary.json")
    args = parser.parse_args()
    if args.summarise is not None:
        summary = summarise(args.summarise)
        target = args.summarise.with_name("grammar_summary.json")
        target.write_text(json.dumps(summary, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
        print(json.dumps({k: v for k, v in summary.items() if k != "ungrammatical"}))
        return
    rows = [r for k, folder in enumerate(args.folders) for r in sample_rows(folder, args.rows, args.seed + k)]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.open("w", encoding="utf-8", newline="") as f:
        writer = csv.writer(f, delimiter="\t", lineterminator="\n")
        writer.writerow([*COLUMNS, "positive_ok", "anchor_ok", "note"])
        for r in rows:
            writer.writerow([r[c] if r[c] is not None else "" for c in COLUMNS] + ["", "", ""])
    print(f"wrote {len(rows)} rows to {args.out}")


if __name__ == "__main__":
    main()
