"""Does the spatial word of each built sub-instruction fit its landmark? (issue 19)

    syfis build --split val_unseen --data-dir ../shared/data --detector annotations --out /tmp/vu
    python benchmarks/spatial_fit.py measure /tmp/vu --name after_val_unseen \\
        --out benchmarks/results/spatial_fit.json
    python benchmarks/spatial_fit.py sample /tmp/vu --rows 100 --out /tmp/spatial_sample.tsv
    # judge the texts by hand, save as benchmarks/results/spatial_judged.tsv (+ the key file), then
    python benchmarks/spatial_fit.py summarise benchmarks/results/spatial_judged.tsv \\
        --key benchmarks/results/spatial_sample_key.tsv

``measure`` reads every text of a build — positive, anchor, each negative — splits it into indicator and
landmark ("walk past" + "chair"), and counts how many fit by ``vocab/landmark_spatial.json``
(:meth:`syfis.motion.spatial.SpatialVocab.fits`), per column and per category, plus the variety of the
positives (distinct phrases per category, the share of the most common). A build made before the fit
filter is measured the same way, which is the before/after comparison.

``sample`` writes a seeded sample of rows for judging by hand *blind*: one line per row with its texts
only (no category, no phrase column), and a key file beside it (row id -> split, traj, step, category)
that ``summarise`` joins after judging.
"""

from __future__ import annotations

import argparse
import csv
import json
import random
from collections import Counter, defaultdict
from pathlib import Path

import pyarrow.parquet as pq

from syfis.io.resources import vocab_dir
from syfis.motion.spatial import SPATIAL_FILE, SpatialVocab

COLUMNS = ["split", "traj_id", "step", "category", "verb", "landmark", "positive", "anchor", "negatives"]


def read_rows(folder: Path) -> list[dict]:
    shards = sorted((folder / "data").glob("*.parquet"))
    if not shards:
        raise SystemExit(f"{folder}: no data/*.parquet shards; build into it first")
    return pq.read_table(shards, columns=COLUMNS).to_pylist()


def split_text(text: str, landmark: str) -> str | None:
    """The indicator of "<indicator> the <landmark>" (None if the text is not of that form)."""
    tail = f" the {landmark}"
    return text[: -len(tail)] if text.endswith(tail) else None


def texts_of(row: dict) -> list[tuple[str, str, str]]:
    """(column, indicator, landmark) of every text of a row."""
    out = [("positive", row["verb"], row["landmark"])]
    if row["anchor"]:
        out.append(("anchor", split_text(row["anchor"], row["landmark"]), row["landmark"]))
    for neg in row["negatives"] or []:
        out.append(("negative", split_text(neg["text"], neg["landmark"]), neg["landmark"]))
    return out


KINDS = ("positive", "anchor", "negative")


def _share(part: int, whole: int) -> float | None:
    return round(part / whole, 4) if whole else None


def measure(rows: list[dict], vocab: SpatialVocab) -> dict:
    total, fit = Counter(), Counter()
    by_cat: dict[str, Counter] = defaultdict(Counter)
    not_fitting: Counter = Counter()
    for row in rows:
        for column, indicator, landmark in texts_of(row):
            if indicator is None:
                continue
            ok = vocab.fits(indicator, landmark)
            total[column] += 1
            fit[column] += ok
            by_cat[row["category"]][f"{column}_total"] += 1
            by_cat[row["category"]][f"{column}_fit"] += ok
            if not ok:
                not_fitting[f"{indicator} the {landmark}"] += 1
    phrases: dict[str, Counter] = defaultdict(Counter)
    for row in rows:
        phrases[row["category"]][row["verb"]] += 1
    variety = {}
    for c, n in sorted(phrases.items()):
        top, top_rows = n.most_common(1)[0]
        variety[c] = {"rows": sum(n.values()), "distinct_phrases": len(n), "most_common": top,
                      "most_common_share": round(top_rows / sum(n.values()), 4)}
    return {
        "rows": len(rows),
        "fit": {c: {"texts": total[c], "fit": fit[c], "share": _share(fit[c], total[c])} for c in KINDS},
        "fit_by_category": {c: {k: _share(v[f"{k}_fit"], v[f"{k}_total"]) for k in KINDS}
                            for c, v in sorted(by_cat.items())},
        "variety": variety,
        "most_common_not_fitting": not_fitting.most_common(15),
    }


def sample(rows: list[dict], n: int, seed: int, out: Path) -> None:
    picked = sorted(random.Random(seed).sample(range(len(rows)), min(n, len(rows))))
    key = out.with_name(out.stem + "_key.tsv")
    with out.open("w", encoding="utf-8", newline="") as f, key.open("w", encoding="utf-8", newline="") as k:
        texts, keys = csv.writer(f, delimiter="\t", lineterminator="\n"), csv.writer(k, delimiter="\t",
                                                                                         lineterminator="\n")
        texts.writerow(["id", "positive", "anchor", "negatives", "positive_fits", "anchor_fits",
                        "negatives_fitting", "note"])
        keys.writerow(["id", "split", "traj_id", "step", "category", "verb", "landmark"])
        for i, r in enumerate(picked):
            row = rows[r]
            negs = " | ".join(neg["text"] for neg in row["negatives"] or [])
            texts.writerow([i, row["positive"], row["anchor"] or "", negs, "", "", "", ""])
            keys.writerow([i, row["split"], row["traj_id"], row["step"], row["category"], row["verb"],
                           row["landmark"]])
    print(f"wrote {len(picked)} rows to {out} (key: {key})")


def summarise(judged: Path, key: Path) -> dict:
    with judged.open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    with key.open(encoding="utf-8") as f:
        cats = {r["id"]: r["category"] for r in csv.DictReader(f, delimiter="\t")}
    pos = sum(r["positive_fits"] == "yes" for r in rows)
    anchors = [r for r in rows if r["anchor"]]
    anc = sum(r["anchor_fits"] == "yes" for r in anchors)
    neg_total = sum(len(r["negatives"].split(" | ")) for r in rows if r["negatives"])
    neg_fit = sum(int(r["negatives_fitting"] or 0) for r in rows if r["negatives"])
    by_cat: dict[str, Counter] = defaultdict(Counter)
    for r in rows:
        by_cat[cats[r["id"]]]["rows"] += 1
        by_cat[cats[r["id"]]]["positive_fits"] += r["positive_fits"] == "yes"
    return {
        "rows": len(rows),
        "positive": {"judged": len(rows), "fit": pos, "share": round(pos / len(rows), 4)},
        "anchor": {"judged": len(anchors), "fit": anc, "share": round(anc / max(len(anchors), 1), 4)},
        "negative": {"judged": neg_total, "fit": neg_fit, "share": round(neg_fit / max(neg_total, 1), 4)},
        "positive_by_category": {c: dict(v) for c, v in sorted(by_cat.items())},
        "not_fitting": [{"text": r["positive"] if r["positive_fits"] != "yes" else r["anchor"],
                         "note": r["note"]} for r in rows
                        if r["positive_fits"] != "yes" or (r["anchor"] and r["anchor_fits"] != "yes")],
        "negative_notes": [r["note"] for r in rows if r["negatives"] and r["note"]
                           and int(r["negatives_fitting"] or 0) < len(r["negatives"].split(" | "))],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("measure")
    m.add_argument("folder", type=Path)
    m.add_argument("--name", required=True, help="key of this build in the results file")
    m.add_argument("--out", type=Path, default=Path("benchmarks/results/spatial_fit.json"))
    m.add_argument("--vocab", type=Path, default=vocab_dir() / SPATIAL_FILE)
    s = sub.add_parser("sample")
    s.add_argument("folder", type=Path)
    s.add_argument("--rows", type=int, default=100)
    s.add_argument("--seed", type=int, default=19)
    s.add_argument("--out", type=Path, default=Path("benchmarks/results/spatial_sample.tsv"))
    j = sub.add_parser("summarise")
    j.add_argument("judged", type=Path)
    j.add_argument("--key", type=Path, required=True)
    args = parser.parse_args()
    if args.cmd == "measure":
        result = measure(read_rows(args.folder), SpatialVocab.load(args.vocab))
        doc = json.loads(args.out.read_text()) if args.out.is_file() else {}
        doc[args.name] = result
        args.out.write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
        print(json.dumps({k: result[k] for k in ("rows", "fit", "variety")}, indent=1))
    elif args.cmd == "sample":
        sample(read_rows(args.folder), args.rows, args.seed, args.out)
    else:
        summary = summarise(args.judged, args.key)
        target = args.judged.with_name("spatial_judged_summary.json")
        target.write_text(json.dumps(summary, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
        print(json.dumps({k: summary[k] for k in ("rows", "positive", "anchor", "negative")}))


if __name__ == "__main__":
    main()
