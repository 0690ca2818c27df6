"""R2R-Last: the sentence rule on hand-written cases and on real R2R text; the derive command."""

from __future__ import annotations

import json
import re

import pytest
from conftest import run_cli

from syfis.data.datadir import DataDir
from syfis.derive.r2r_last import derive_r2r_last, last_sentence, sentences


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("Walk forward. Turn left and stop. ", ["Walk forward.", "Turn left and stop."]),
        ("Go up the stairs.Then wait.\n", ["Go up the stairs.", "Then wait."]),  # no blank
        ("Exit left.turn right and go in. ", ["Exit left.", "turn right and go in."]),  # lower case after
        ("Walk past the T.V. and stop. ", ["Walk past the T.V. and stop."]),  # dotted abbreviation
        ("Pass the T.V. Then stop.", ["Pass the T.V.", "Then stop."]),
        ("Walk 2.5 m ahead. Stop. ", ["Walk 2.5 m ahead.", "Stop."]),  # a decimal; "Stop." alone
        ("Turn left. .", ["Turn left."]),  # a stray period is no sentence
        ('Enter the door labeled "Shop". ', ['Enter the door labeled "Shop".']),
        ('Go to the "Lounge." Then wait', ['Go to the "Lounge."', "Then wait"]),  # no final period
        ("Go down... then stop.", ["Go down...", "then stop."]),
        ("Why stop? Go on!", ["Why stop?", "Go on!"]),
        # a line break ends a sentence (annotators wrote steps one per line, without periods)
        ("Go to the white rug\r\nGo to the brown rug\r\nGo to the table. ",
         ["Go to the white rug", "Go to the brown rug", "Go to the table."]),
        ("Walk on\nstop here\n", ["Walk on", "stop here"]),
        ("Go left.\r\nthen wait", ["Go left.", "then wait"]),
        # stray punctuation after the end is dropped; the first terminator run is kept
        ("Stop right before the rug.,. ", ["Stop right before the rug."]),
        ("Turn left,. Then wait ,", ["Turn left.", "Then wait"]),
        ("Walk on?! ", ["Walk on?!"]),
        ("Wait near the table . ", ["Wait near the table ."]),  # only stray marks go, not blanks
    ],
)
def test_sentence_rule(text, expected):
    assert sentences(text) == expected
    assert last_sentence(text) == expected[-1]


def test_text_without_words_is_kept_stripped():
    assert last_sentence(" . ") == "."


def test_records_keep_ids_paths_and_order():
    recs = [{"scan": "s", "path_id": 7, "path": ["a", "b"], "heading": 1.0, "distance": 2.0,
             "instructions": ["Go. Stop here. ", "Walk on"]}]
    out = derive_r2r_last(recs)
    assert out == [{**recs[0], "instructions": ["Stop here.", "Walk on"]}]
    assert recs[0]["instructions"] == ["Go. Stop here. ", "Walk on"]  # the input is not changed


def test_cli_on_the_sample_world(sample_world, tmp_path):
    out = tmp_path / "last.json"
    result = run_cli("derive", "r2r-last", "--split", "val_seen", "--data-dir", sample_world.root,
                     "--out", out)
    assert result.exit_code == 0, result.output
    r2r = json.loads(sample_world.r2r_file("val_seen").read_text())
    last = json.loads(out.read_text())
    assert [r["path_id"] for r in last] == [r["path_id"] for r in r2r]
    assert [len(r["instructions"]) for r in last] == [len(r["instructions"]) for r in r2r]
    # the world's own file is the same derivation
    assert last == json.loads(sample_world.r2r_last_file("val_seen").read_text())


@pytest.mark.shared_data
def test_real_r2r_last(shared_data):
    data = DataDir.open(shared_data)
    short = {}
    for split in ("train", "val_seen", "val_unseen"):
        recs = derive_r2r_last(json.loads(data.r2r_file(split).read_text()))
        short[split] = sum(len(t.split()) < 3 for r in recs for t in r["instructions"])
    # last sentences under three words ("Wait there.", "Stop.", ...): 602 of 17,409 instructions
    assert short == {"train": 496, "val_seen": 34, "val_unseen": 72}
    train = {r["path_id"]: r for r in json.loads(data.r2r_file("train").read_text())}
    val_seen = {r["path_id"]: r for r in json.loads(data.r2r_file("val_seen").read_text())}
    val_unseen = {r["path_id"]: r for r in json.loads(data.r2r_file("val_unseen").read_text())}
    # no last sentence keeps a line break or the blank R2R texts end with
    for recs in (train, val_seen, val_unseen):
        for r in recs.values():
            for t in r["instructions"]:
                assert not re.search(r"[\r\n]|\s$", last_sentence(t)), (r["path_id"], t)

    checked = {  # (split records, path_id, instruction) -> its last sentence, read by hand
        (0, 3158, 2): "Then go up the right hand side of the red steps and wait at the top.",  # "stairs.Then"
        (0, 828, 2): "turn right and go into bedroom.",  # "hard left.turn right"
        (0, 5960, 1): 'Walk through a ninety degree arc to the left and enter through the glass door labeled '
                      '"Nerolie Shop".',
        (1, 5057, 0): "Stop.",
        (1, 2603, 1): "Wait here.",  # after a double blank
        (1, 4599, 2): "Stop at the bottom of the stairs.",  # "patio.Stop"
        # val texts written one step per line ("Go to the white rug\r\nGo to the brown rug\r\n...")
        (2, 1125, 2): "Go to the pool table.",
        (1, 82, 2): "stop in between the two pillars looking at the bed.",
        (2, 774, 1): "continue forward and go up 1 2 steps.",
        (2, 1616, 0): "Turn into the first doorway on the left, stop.",  # periods and line breaks
        # stray ",." after the last period
        (2, 6007, 1): "Walk all the way to the bottom on both flight of stairs, Walk straigh the the "
                      "hallway to your left, and stop right before the rug.",
    }
    for (which, pid, j), expected in checked.items():
        text = (train, val_seen, val_unseen)[which][pid]["instructions"][j]
        assert last_sentence(text) == expected, (pid, j, text)


@pytest.mark.shared_data
def test_real_val_unseen_through_the_command(shared_data, tmp_path):
    """The 12 line-separated val texts, through a real `syfis derive r2r-last` process."""
    import os
    import subprocess
    import sys

    from conftest import REPO

    out = tmp_path / "last.json"
    cmd = [sys.executable, "-m", "syfis.cli.app", "derive", "r2r-last", "--split", "val_unseen",
           "--data-dir", str(shared_data), "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO,
                          env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=120)
    assert proc.returncode == 0, proc.stderr
    last = {r["path_id"]: r["instructions"] for r in json.loads(out.read_text())}
    assert last[1125][2] == "Go to the pool table."
    assert last[6007][1].endswith("and stop right before the rug.")
    assert not any("\n" in t or "\r" in t for texts in last.values() for t in texts)


def test_derive_says_in_one_line_where_it_wrote(tmp_path, sample_world):
    """Issue 28 item 7: by default the file goes into the data dir; the verb says so, with the full path."""
    import shutil

    data = tmp_path / "data"
    for folder in ("r2r", "connectivity"):  # what the verb reads; no r2r_last/ yet
        shutil.copytree(sample_world.root / folder, data / folder)
    result = run_cli("derive", "r2r-last", "--split", "val_seen", "--data-dir", data)
    assert result.exit_code == 0, result.output
    target = (data / "r2r_last" / "R2R-Last_val_seen.json").resolve()
    lines = [line for line in result.stdout.splitlines() if line.strip()]
    assert len(lines) == 1, result.stdout
    assert lines[0].startswith("R2R_val_seen.json: ") and lines[0].endswith(
        f"-> {target} (the data dir's R2R-Last file, where --dataset r2r-last reads it; --out FILE writes "
        "elsewhere)"), lines[0]
    assert json.loads(target.read_text())
    out = tmp_path / "mine.json"
    result = run_cli("derive", "r2r-last", "--split", "val_seen", "--data-dir", data, "--out", out)
    assert result.stdout.strip().endswith(f"-> {out.resolve()}"), result.stdout
