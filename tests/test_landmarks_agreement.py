"""`syfis eval-landmarks`: which sub-instruction covers a step, the match rule, the metrics (by hand)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest
from conftest import run_cli

from syfis.landmarks.agreement import Row, covered_steps, evaluate, head_noun, sub_instructions


def test_a_chunk_covers_its_moves_and_the_last_one_the_stop():
    assert covered_steps((0, 2), 4) == (0, 1)
    assert covered_steps((2, 3), 4) == (2, 3)  # move 2 -> 3 and the STOP at viewpoint 3
    assert covered_steps((3, 3), 4) == (3,)
    assert covered_steps((1, 1), 4) == (1,)
    assert head_noun("dining chairs") == "chair" and head_noun("glass") == "glass" and head_noun("") == ""


# One path of 4 viewpoints (steps 0, 1, 2 and the STOP 3), two instructions.
EPISODE = SimpleNamespace(path_id=7, path=["a", "b", "c", "d"], sub_instructions=[
    [["walk", "past", "the", "chairs"], ["stop", "at", "the", "bed"]],
    [["go", "to", "the", "kitchen"]],
    [["turn", "left"], ["wait", "by", "the", "lamp"]],
], chunks=[[(0, 2), (2, 3)], [(0, 3)], [(0, 1), (1, 1)]])

ROWS = [Row("7", 0, "dining chair", ("dining chair", "lamp"), ("dining chair",)),
        Row("7", 1, "lamp", ("lamp",), (), fallback=True),
        Row("7", 3, "bed", ("bed",), ("bed",))]


def test_agreement_by_hand():
    subs = sub_instructions([EPISODE])
    assert [s.steps for s in subs] == [(0, 1), (2, 3), (0, 1, 2, 3), (0,), (1,)]
    m = evaluate(ROWS, subs, steps=4, room_names=["kitchen"], seed=0)
    # "chairs" names "dining chair"; "bed" at STOP; the kitchen sentence names none of its 3 rows;
    # "turn left" (step 0) names nothing; "wait by the lamp" covers step 1 whose row is "lamp".
    assert m["agreement"] == {"agreed": 3, "covered": 5, "all": 5, "over_covered": 0.6, "over_all": 0.6}
    assert m["coverage"] == 0.75
    assert m["distinctive_share"] == pytest.approx(2 / 3)
    assert m["most_frequent_landmark"] == {"landmark": "bed", "rows": 1, "share": pytest.approx(1 / 3)}
    # rows x covering sub-instructions: step 0 in 3 (named by 1), step 1 in 3 (1), STOP in 2 (1)
    assert m["kinds"] == {"object": {"rows": 3, "pairs": 8, "precision": 3 / 8}}
    # chance: every target view but step 0's has one label, the row's own
    assert m["chance_target_label"]["agreed"] in (2, 3)


def test_permuted_and_chance_keep_a_constant_landmark_and_kinds_follow_the_tier():
    rows = [Row("7", s, "stairs", ("stairs",)) for s in (0, 1, 3)]
    subs = sub_instructions([EPISODE])
    m = evaluate(rows, subs, steps=4, seed=3)
    assert m["agreement"] == m["permuted"] == m["chance_target_label"]
    assert m["agreement"]["agreed"] == 0 and m["lift_over_permuted"]["over_all"] == 0
    tiered = [Row("7", 0, "kitchen", tier="room"), Row("7", 1, "", tier="motion_only"),
              Row("7", 3, "stairs", tier="stairs")]
    k = evaluate(tiered, subs, steps=4)
    assert set(k["kinds"]) == {"room", "none", "stairs"}
    assert k["kinds"]["room"]["precision"] == pytest.approx(1 / 3)  # kitchen: 1 of 3
    assert k["distinctive_share"] == pytest.approx(2 / 3) and k["motion_only_rows"] == 1


def test_the_verb_on_a_sample_build(sample_world, tmp_path):
    out = tmp_path / "build"
    built = run_cli("build", "--split", "val_seen", "--data-dir", sample_world.root, "--out", out)
    assert built.exit_code == 0, built.output
    fg = sample_world.root / "fgr2r" / "FGR2R_val_seen.json"
    result = run_cli("eval-landmarks", out, "--fgr2r", fg, "--json", tmp_path / "m.json")
    assert result.exit_code == 0, result.output
    assert "permuted across rows" in result.output and "precision per kind" in result.output
    report = json.loads((tmp_path / "m.json").read_text())
    info = json.loads((out / "meta" / "info.json").read_text())["splits"]["val_seen"]
    assert report["rows"] == info["rows"] and report["steps"] == info["steps"]
    again = run_cli("eval-landmarks", out, "--fgr2r", fg, "--json", tmp_path / "m.json")
    assert again.exit_code != 0 and "--overwrite" in again.output
    wrong = run_cli("eval-landmarks", out, "--fgr2r", sample_world.root / "fgr2r" / "FGR2R_train.json")
    assert wrong.exit_code != 0 and "none of the build's paths" in wrong.output
