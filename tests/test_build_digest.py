"""The rows of the sample-world build are pinned: a refactoring of the builder must not move them.

The digests were computed from the builder as it was before the streaming rewrite (issue 12), with
default options: each shard's rows as JSON (``to_pylist``, sorted keys) hashed with SHA-256. A change
that is meant to change rows (e.g. new sub-instruction wording) updates them deliberately.
"""

from __future__ import annotations

import hashlib
import json

import pyarrow.parquet as pq
import pytest
from conftest import run_cli

# Updated on merging issue 12 with issue 13 item 5 (i13b): the sub-instructions now carry spatial
# indicators ("turn left towards the chair": phrases drawn from PhraseBook.indicators, template
# "{verb} the {landmark}"), which changes the positive/anchor/negative/verb texts on purpose. Checked at
# the merge: the streaming builder with the old phrase file, bare phrases and "{verb} {landmark}" gives
# the previous digests (train 98297cc3…, val_unseen 2ea83c88…), and the pre-rewrite builder with i13b's
# wording gives these.
# Updated for issue 19: each phrase (positive, anchor, every negative) is now drawn among the phrases whose
# spatial word fits its landmark (vocab/landmark_spatial.json, syfis.builder.fit), which changes the
# positive/anchor/negative/verb texts on purpose; row counts and categories are unchanged. Checked when
# changing them: the same builder with every phrase fitting every landmark (no spatial vocabulary) gives
# the previous digests (train 35bd23fe…, val_unseen 9c70fa77…), so nothing else moved
# (test_without_spatial_vocabulary_rows_are_the_previous_ones).
PINNED = {
    "train": (1705, "375cb78b727afba8d8d0f5704787495da17ba34223d242ed4b360eeaf2b47704"),
    "val_unseen": (642, "48f8152a75d69725bd81b3521d2038dafc2317850d540573fd8cb6ca1602c5d9"),
}
# Issue 25: these are the rows of `--landmark-rule paper`, byte-identical to the builder before it. The
# default rule (landmark tiers, a row for every step) is pinned below; checked by hand when pinned on
# val_unseen path 385 (8 steps): three climbing moves are "stairs" with UP phrases said alone ("ascend the
# stairs", "go straight up the stairs") and no negative of the stairs group although T holds stairs; a
# distinctive mirror, then stairs distinctive in T; "move into the bedroom" entering it with the other
# candidate's room among the negatives ("pass through the bathroom"); "walk by the bed" from the view
# ahead; the STOP "stand in the bedroom" (another candidate is in the bedroom too: fallback).
# Updated for issue 25 item 6: the default rule draws phrases by tempered R2R frequency (p ∝ count^0.5),
# which changes phrase texts only (the previous digests: train 28014e44…, val_unseen 819c4602…). Checked
# by hand on path 385: the same tiers, landmarks and negative landmarks; the climbs now "climb the stairs",
# "walk up the stairs", "go up the stairs" (were "ascend", "start up", "go straight up the stairs"), the
# negatives' "stop by the door", "wait next to the bed" (were "stand at", "wait near").
PINNED_DEFAULT = {
    "train": (2066, "25dcb6ae7ade69a74f8174768f6aa17e3277cf510eb45d30e89869b006e0b8f1"),
    "val_unseen": (784, "6b2861435fca0336fd3a6d98732879bdf12fefae88deaf7636de4fc241b6e774"),
}
# The rows of the builder before issue 19 (every phrase of a category fitting every landmark).
PINNED_WITHOUT_FIT = {
    "train": (1705, "35bd23feba240740db4cb47edeee43b00d826a93e99aaf01b3402cb82d6eab50"),
    "val_unseen": (642, "9c70fa77d20e99843c27693637558887254b981069474ed31c59d774e9ea89fd"),
}


def rows_digest(path) -> tuple[int, str]:
    rows = pq.read_table(path).to_pylist()
    return len(rows), hashlib.sha256(json.dumps(rows, sort_keys=True, default=str).encode()).hexdigest()


@pytest.mark.parametrize("split", sorted(PINNED))
def test_sample_world_rows_are_pinned(tmp_path, split):
    out = tmp_path / "out"
    result = run_cli("build", "--split", split, "--out", out, "--landmark-rule", "paper")
    assert result.exit_code == 0, result.output
    shards = sorted((out / "data").glob(f"{split}-*.parquet"))
    assert [s.name for s in shards] == [f"{split}-00000-of-00001.parquet"]
    assert pq.read_schema(shards[0]).names[:3] == ["split", "scan", "path_id"]
    assert rows_digest(shards[0]) == PINNED[split]


@pytest.mark.parametrize("split", sorted(PINNED_DEFAULT))
def test_default_rule_rows_are_pinned(tmp_path, split):
    out = tmp_path / "out"
    result = run_cli("build", "--split", split, "--out", out)
    assert result.exit_code == 0, result.output
    assert rows_digest(out / "data" / f"{split}-00000-of-00001.parquet") == PINNED_DEFAULT[split]


def test_without_spatial_vocabulary_rows_are_the_previous_ones(tmp_path, monkeypatch):
    """The fit filter is the only change of issue 19: with every phrase fitting, the old rows come back."""
    from syfis.motion import spatial

    monkeypatch.setattr(spatial.SpatialVocab, "load", classmethod(lambda cls, path: None))
    out = tmp_path / "out"
    result = run_cli("build", "--split", "val_unseen", "--out", out, "--landmark-rule", "paper")
    assert result.exit_code == 0, result.output
    assert rows_digest(out / "data" / "val_unseen-00000-of-00001.parquet") == PINNED_WITHOUT_FIT["val_unseen"]


def test_rows_do_not_depend_on_chunks_shards_or_workers(tmp_path, monkeypatch):
    """Tiny reading chunks (scans first met late, repeated ids across chunks, ids out of order, so the
    spill is scattered into buckets), tiny assembly chunks, 3 shards in 2 workers: the same rows."""
    from syfis.builder import shards, trajectories

    monkeypatch.setattr(trajectories, "CHUNK_RECORDS", 7)  # record-by-record reader
    monkeypatch.setattr(trajectories, "_FAST_BLOCK", 2000)  # line reader (a few records a block)
    monkeypatch.setattr(shards, "CHUNK_TRAJECTORIES", 5)
    out = tmp_path / "out"
    result = run_cli("build", "--split", "train", "--out", out, "--num-shards", "3", "--workers", "2",
                     "--landmark-rule", "paper")
    assert result.exit_code == 0, result.output
    files = sorted((out / "data").glob("train-*.parquet"))
    assert len(files) == 3
    rows = [row for s in files for row in pq.read_table(s).to_pylist()]
    digest = hashlib.sha256(json.dumps(rows, sort_keys=True, default=str).encode()).hexdigest()
    assert (len(rows), digest) == PINNED["train"]
    # The default rule's weighted draws come from the same per-step streams: the same rows too.
    result = run_cli("build", "--split", "train", "--out", tmp_path / "default", "--num-shards", "3",
                     "--workers", "2")
    assert result.exit_code == 0, result.output
    rows = [row for s in sorted((tmp_path / "default" / "data").glob("train-*.parquet"))
            for row in pq.read_table(s).to_pylist()]
    digest = hashlib.sha256(json.dumps(rows, sort_keys=True, default=str).encode()).hexdigest()
    assert (len(rows), digest) == PINNED_DEFAULT["train"]
    # The same trajectories one record per line: Arrow's line reader, a few records per block.
    from syfis.builder.augment import write_r2r
    from syfis.sample import default_sample_world

    lines = tmp_path / "train_lines.json"
    write_r2r(json.loads(default_sample_world().r2r_file("train").read_text()), lines)
    for workers in ("1", "3"):  # blocks parsed in this thread, or three at a time in threads
        result = run_cli("build", "--split", "train", "--trajectories", lines, "--out", tmp_path / workers,
                         "--workers", workers, "--landmark-rule", "paper")
        assert result.exit_code == 0, result.output
        assert rows_digest(tmp_path / workers / "data" / "train-00000-of-00001.parquet") == PINNED["train"]
