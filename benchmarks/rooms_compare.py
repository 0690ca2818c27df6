"""Room types of viewpoints: the curated map (vocab/room_types.json) against a model fit on R2R train text.

Protocol (fixed before the run, issue 25 item 3):
- **Text model**: multinomial naive Bayes, Laplace α = 1, over the canonical labels visible at a viewpoint
  (each label once). Fit on R2R *train* only: every instruction whose last sentence names exactly one room
  type (the room words of vocab/room_types.json) gives one example, (labels at the path's last viewpoint,
  that room). It abstains when its posterior is below 0.5. The same room types, so both say the same words.
- **Curated map**: ``RoomMap.infer`` with the shipped thresholds, no fitting.
- **Measure** on val_seen with FG-R2R: every human sub-instruction that names a room type, judged at the
  viewpoint its chunk ends on: coverage (a room inferred), precision (the inferred room is among the
  named ones, of those inferred) and recall (of all). Subsets: the STOP sub-instruction (its chunk ends
  at the goal) and sub-instructions that enter ("enter", "into"). A constant guess of the most frequent
  train room is the floor.
- **Unseen houses**: the same with the model fit on the train paths of one half of the scans (by a hash of
  the scan id) and scored on the val_seen sub-instructions of the other half, both ways.
- **Decision rule**: the source with the higher recall over all room-naming sub-instructions is used by
  the build; within 0.02 the curated map (documented, no training data needed).

    nice -n 10 python benchmarks/rooms_compare.py --data-dir ../shared/data   # -> results/rooms_compare.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
from collections import Counter
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def text_model(episodes, labels_at, room_map):
    from syfis.landmarks.rooms import RoomModel, count_examples, room_examples

    rooms, labels = count_examples(room_examples(episodes, labels_at, room_map))
    return RoomModel.from_counts({r: room_map.names[r] for r in rooms}, rooms, labels), rooms


def half_of(scan: str) -> int:
    return int(hashlib.sha256(scan.encode()).hexdigest(), 16) % 2


def score(infer, episodes, labels_at, room_map) -> dict:
    from syfis.landmarks.rooms import named_rooms

    tallies = {name: Counter() for name in ("all", "stop", "entering")}
    for ep in episodes:
        for subs, chunks in zip(ep.sub_instructions, ep.chunks, strict=True):
            for words, (_a, b) in zip(subs, chunks, strict=True):
                named = named_rooms(words, room_map)
                if not named:
                    continue
                room = infer(labels_at(ep.scan, ep.path[b]))
                groups = ["all"] + (["stop"] if b == len(ep.path) - 1 else []) + (
                    ["entering"] if {"enter", "into"} & set(words) else [])
                for g in groups:
                    tallies[g]["n"] += 1
                    tallies[g]["inferred"] += room is not None
                    tallies[g]["hit"] += room in named
    out = {}
    for g, t in tallies.items():
        n, inferred, hit = t["n"], t["inferred"], t["hit"]
        out[g] = {"sub_instructions": n, "coverage": inferred / n if n else None,
                  "precision": hit / inferred if inferred else None, "recall": hit / n if n else None}
    return out


def compare(train, fg, labels_at, room_map) -> dict:
    model, train_rooms = text_model(train, labels_at, room_map)
    majority = max(train_rooms, key=lambda r: (train_rooms[r], r))
    return {"curated_map": score(room_map.infer, fg, labels_at, room_map),
            "text_model": score(model.infer, fg, labels_at, room_map),
            f"constant_{majority.replace(' ', '_')}": score(lambda _l: majority, fg, labels_at, room_map),
            "train_examples": train_rooms}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=RESULTS / "rooms_compare.json")
    args = ap.parse_args()
    from syfis.data.datadir import DataDir
    from syfis.landmarks.canonical import load_canonical
    from syfis.landmarks.rooms import load_room_map
    from syfis.landmarks.rooms_fit import annotation_labels
    from syfis.world.episodes import read_episodes, read_fgr2r

    data = DataDir.open(args.data_dir)
    canon = load_canonical()
    room_map = load_room_map(canon=canon)
    train = read_episodes(data.r2r_file("train"), require_path=True)
    fg, _ = read_fgr2r(data.fgr2r_file("val_seen"))
    report: dict = {"protocol": __doc__.split("Protocol")[1].split("    nice")[0].strip(), "results": {}}
    for views, kept in (("all", None), ("level", range(12, 24))):
        labels_at = annotation_labels(data.annotations_dir, canon, kept)
        report["results"][views] = compare(train, fg, labels_at, room_map)
    # Houses the model has not seen: fit on the train paths of one half of the scans, score the
    # val_seen sub-instructions of the other half (both halves, all views).
    labels_at = annotation_labels(data.annotations_dir, canon)
    for h in (0, 1):
        report["results"][f"unseen_houses_{h}"] = compare(
            [ep for ep in train if half_of(ep.scan) == h], [ep for ep in fg if half_of(ep.scan) != h],
            labels_at, room_map)
    r = report["results"]["all"]
    gap = r["curated_map"]["all"]["recall"] - r["text_model"]["all"]["recall"]
    choice = "curated map" if gap > -0.02 else "text model"
    report["decision"] = f"{choice} (recall gap {gap:+.3f}, all views)"
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    for views, res in report["results"].items():
        for name, m in res.items():
            if name != "train_examples":
                print(views, name, {g: {k: round(v, 3) if isinstance(v, float) else v for k, v in x.items()}
                                    for g, x in m.items()})
    print(report["decision"], "->", args.out)


if __name__ == "__main__":
    main()
