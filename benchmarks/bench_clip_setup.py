"""CLIP model set-up: from the start of `syfis landmarks` to its first labels, with a local checkpoint.

Not a test: run on demand. Its commands run under `nice -n 10` already (do not nice the script too:
nice values add up, and at 19 a loaded machine starves them). Issue 21 ("CLIP model set-up").

    python benchmarks/bench_clip_setup.py [--data-dir ../shared/data] [--work /tmp/syfis-bench-clipsetup]
                                          [--model ViT-B-32] [--baseline-commit 419b2bd]

1. saves a seeded random ``--model`` (ViT-B-32: 151M parameters) as a local checkpoint file, the way a
   user's downloaded weights look (untimed);
2. writes synthetic CLIP view features (R2R TSV layout, 512 wide) for the scan of one R2R train path,
   and that path as a one-record trajectory file (untimed);
3. times ``syfis landmarks --detector clip --clip-pretrained CHECKPOINT --image-embeddings FEATURES
   --trajectories ONE_PATH`` — the whole command, so the figure is an upper bound of "start to first
   label": Python and torch start-up, model creation and loading, the label embeddings, labelling the
   path's views (a few hundred, a fraction of a second) and writing the table —
   *cold* (no cached label embeddings: the 686 prompts are encoded and cached) and *warm* (twice: a
   new table beside the cache, so every view is labelled again but the prompts are not re-encoded);
4. with ``--baseline-commit``, the same cold and warm commands with the code of that commit (before
   issue 21's label cache, 419b2bd, the warm run encodes the prompts again).

``--vocab-lines N`` labels with the first N vocabulary lines only, so that the cold runs encode fewer
prompts (encoding is linear in the prompts; a warm start reads the cached matrix whatever its size).

Wall and CPU seconds (user + sys, the process tree) and peak RSS per run go to
benchmarks/results/clip_setup.json. The machine is shared: wall times are loaded, CPU seconds compare.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_build import baseline, baseline_src, syfis, timed  # noqa: E402  (shared measurements)
from bench_clip_features import write_synthetic_features  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results" / "clip_setup.json"
TARGETS = {"warm_start_to_first_label_s": 10.0}


def checkpoint_of(model: str, path: Path) -> None:
    import open_clip
    import torch

    torch.manual_seed(0)
    torch.save(open_clip.create_model(model, pretrained=None).state_dict(), path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data-dir", type=Path, default=REPO.parent / "shared" / "data")
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "syfis-bench-clipsetup")
    ap.add_argument("--model", default="ViT-B-32")
    ap.add_argument("--baseline-commit", default=None)
    ap.add_argument("--vocab-lines", type=int, default=0,
                    help="use only the first N lines of the vocabulary (0: all): on a loaded machine the "
                         "cold runs encode fewer prompts; a warm start reads the cache whatever its size")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    work = args.work
    work.mkdir(parents=True, exist_ok=True)
    checkpoint = work / f"{args.model}-random-seed0.pt"
    if not checkpoint.is_file():
        checkpoint_of(args.model, checkpoint)
    record = json.loads((args.data_dir / "r2r" / "R2R_train.json").read_text())[0]
    one_path = work / "one_path.json"
    one_path.write_text(json.dumps([record]))
    features = work / "features.tsv"
    if not features.is_file():
        connectivity = work / "connectivity"
        connectivity.mkdir(exist_ok=True)
        name = f"{record['scan']}_connectivity.json"
        shutil.copy(args.data_dir / "connectivity" / name, connectivity / name)
        write_synthetic_features(connectivity, features, 512)
    vocab: list[str] = []
    if args.vocab_lines:
        from syfis.landmarks.clip import default_vocabulary_path

        lines = [ln for ln in default_vocabulary_path().read_text().splitlines()
                 if ln.strip() and not ln.lstrip().startswith("#")][: args.vocab_lines]
        (work / "vocab.txt").write_text("\n".join(lines) + "\n")
        vocab = ["--vocab", str(work / "vocab.txt")]
    command = ["landmarks", "--data-dir", str(args.data_dir), "--trajectories", str(one_path), *vocab,
               "--detector", "clip", "--clip-model", args.model, "--clip-pretrained", str(checkpoint),
               "--image-embeddings", str(features), "--device", "cpu", "--no-progress"]
    runs: dict = {}

    def run(name: str, table: Path, src: Path | None = None) -> None:
        table.unlink(missing_ok=True)  # every view is labelled again; a cache beside it is kept
        cmd = [*command, "--table", str(table)]
        load = os.getloadavg()
        runs[name] = {**timed(baseline(src, *cmd) if src else syfis(*cmd), work / f"{name}.log"),
                      "load_avg_before": load}
        print(name, runs[name], flush=True)

    table = work / "landmarks" / "clip.parquet"
    shutil.rmtree(table.with_name(table.name + ".labels"), ignore_errors=True)
    run("cold", table)
    run("warm", table)
    run("warm_again", table)
    if args.baseline_commit:
        src = baseline_src(args.baseline_commit, work)
        run("before_cold", work / "before" / "clip.parquet", src)
        run("before_warm", work / "before" / "clip.parquet", src)  # its own cache, if that code has one
    result = {"machine": {"cpus": os.cpu_count()}, "model": args.model, "targets": TARGETS,
              "vocabulary_lines": args.vocab_lines or "all",
              "checkpoint_bytes": checkpoint.stat().st_size, "runs": runs}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
