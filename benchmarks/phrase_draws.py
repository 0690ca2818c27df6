"""How a build's motion phrases are spread against R2R's (issue 25 item 6: tempered frequency draws).

For each given build (a `syfis build` output folder): per category, how many rows say each phrase (the
``verb`` column: the phrase with its spatial indicator), the share of rows whose phrase is among R2R
train's 10 most said of the category (``PhraseBook.indicator_counts``), the mean log R2R count of the
drawn phrases, how many distinct phrases, and a few STOP phrases by name ("stop at": 1,160 R2R uses,
"stop past": 9). The fit filter (docs/build.md, spatial fit) decides which phrases a row may say, so
a build's shares follow the weights only among the phrases that fit each landmark.

UP/DOWN rows that say "the stairs" use the climbing phrase alone ("go up the stairs"), whose weight is
that of its indicator ("go up towards"); their top-10 share is not comparable and is left out.

    python benchmarks/phrase_draws.py NAME=BUILD_DIR ... --json results/issue25/phrase_draws.json
"""

from __future__ import annotations

import argparse
import json
import math
from collections import Counter
from pathlib import Path

import pyarrow.parquet as pq

from syfis.motion import PhraseBook

CATEGORIES = ("STOP", "FORWARD", "LEFT", "RIGHT")
NAMED_STOP = ("stop next to", "stop in", "stop at", "wait in", "stand in", "stop past", "pause by",
              "come to a stop near")


def spread(build: Path, book: PhraseBook) -> dict:
    rows = [r for f in sorted((build / "data").glob("*.parquet"))
            for r in pq.read_table(f, columns=["category", "verb"]).to_pylist()]
    out = {}
    for category in CATEGORIES:
        r2r = book.indicator_counts(category)
        top10 = set(sorted(r2r, key=lambda k: (-r2r[k], k))[:10])
        said = Counter(r["verb"] for r in rows if r["category"] == category)
        n = max(sum(said.values()), 1)
        out[category] = {
            "rows": sum(said.values()),
            "distinct": len(said),
            "r2r_top10_share": round(sum(said[k] for k in top10) / n, 4),
            "mean_log_r2r_count": round(sum(c * math.log(r2r.get(k, 1)) for k, c in said.items()) / n, 3),
        }
        if category == "STOP":
            out[category]["rows_of"] = {k: said[k] for k in NAMED_STOP}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("builds", nargs="+", help="NAME=BUILD_DIR")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    book = PhraseBook.load()
    r2r = book.indicator_counts("STOP")
    total = sum(r2r.values())
    tempered = sum(v ** 0.5 for v in r2r.values())
    result = {"r2r_stop": {k: {"count": r2r[k], "share": round(r2r[k] / total, 4),
                               "share_T0.5": round(r2r[k] ** 0.5 / tempered, 4)} for k in NAMED_STOP}}
    for item in args.builds:
        name, _, folder = item.partition("=")
        result[name] = spread(Path(folder), book)
    text = json.dumps(result, indent=1)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")


if __name__ == "__main__":
    main()
