"""`syfis eval-motion`: agreement with FG-R2R sub-instructions on a hand-made file with a known confusion."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import run_cli
from test_motion_rules import SCAN, write_house

from syfis.motion import CATEGORIES, MotionRule
from syfis.motion.agreement import chunk_moves, direction_label, evaluate_fgr2r_file


def _record(path_id, path, subs, chunks):
    return {"scan": SCAN, "path_id": path_id, "path": path, "heading": 0.0, "distance": 1.0,
            "instructions": [" ".join(" ".join(s) for s in instr) or "x" for instr in subs],
            "new_instructions": repr(subs), "chunk_view": chunks}


@pytest.fixture
def world(tmp_path):
    write_house(tmp_path / "connectivity")
    records = [
        # paper: [RIGHT, FORWARD, STOP]; reference: [FORWARD, FORWARD, STOP]
        _record(1, ["c", "e", "e2"],
                [[["turn", "right"], ["walk", "straight"], ["stop"]],
                 [["turn", "left"], ["walk", "to", "the", "door"], ["and", "wait"]],
                 [["go", "left"], ["stop"]]],
                [[[1, 2], [2, 3], [3, 3]], [[1, 2], [2, 3], [2, 3]], [[1, 3]]]),  # last: 2 subs, 1 chunk
        _record(2, ["c", "up"], [[["go", "up", "the", "stair"], ["walk", "down", "the", "hall"]]],
                [[[1, 2], [1, 2]]]),
        _record(3, ["c", "down"], [[["go", "down", "the", "stair", "and", "turn", "left"]]], [[[1, 2]]]),
    ]
    fg = tmp_path / "FGR2R_tiny.json"
    fg.write_text(json.dumps(records))
    return tmp_path, fg


def _expected(pairs):
    conf = np.zeros((6, 6), dtype=int)
    for human, rule in pairs:
        conf[CATEGORIES.index(human), CATEGORIES.index(rule)] += 1
    return conf.tolist()


def test_direction_words():
    assert direction_label(["turn", "left", "at", "the", "right", "door"]) == "LEFT"
    assert direction_label(["walk", "down", "the", "hall"]) is None
    assert direction_label(["walk", "down", "the", "stair"]) == "DOWN"
    assert direction_label(["head", "upstairs"]) == "UP"
    assert direction_label(["wait", "there"]) == "STOP"
    assert direction_label(["go", "straight"]) == "FORWARD"
    cats = ["RIGHT", "FORWARD", "STOP"]
    assert chunk_moves(cats, 0, 1) == ["RIGHT"]
    assert chunk_moves(cats, 1, 2) == ["FORWARD", "STOP"]  # the chunk ends at the goal
    assert chunk_moves(cats, 2, 2) == ["STOP"]


def test_known_confusion_for_both_rules(world):
    root, fg = world
    graphs = write_house(root / "connectivity")
    paper = evaluate_fgr2r_file(fg, graphs, MotionRule("paper")).to_dict()
    assert paper["sub_instructions"] == 9 and paper["scored"] == 7 and paper["unlabelled"] == 2
    assert paper["skipped_instructions"] == 1
    assert paper["first_move"]["confusion"] == _expected([
        ("RIGHT", "RIGHT"), ("FORWARD", "FORWARD"), ("STOP", "STOP"), ("LEFT", "RIGHT"), ("STOP", "FORWARD"),
        ("UP", "UP"), ("DOWN", "DOWN")])
    assert paper["first_move"]["accuracy"] == pytest.approx(5 / 7)
    assert paper["first_move"]["recall"]["STOP"] == pytest.approx(0.5)
    assert paper["first_move"]["recall"]["LEFT"] == 0.0
    # mean of FORWARD 1, LEFT 0, RIGHT 1, UP 1, DOWN 1, STOP 1/2
    assert paper["first_move"]["macro_recall"] == pytest.approx(4.5 / 6)
    assert paper["any_move"]["accuracy"] == pytest.approx(6 / 7)  # "and wait" covers the arrival
    reference = evaluate_fgr2r_file(fg, graphs, MotionRule("reference")).to_dict()
    assert reference["first_move"]["confusion"] == _expected([
        ("RIGHT", "FORWARD"), ("FORWARD", "FORWARD"), ("STOP", "STOP"), ("LEFT", "FORWARD"),
        ("STOP", "FORWARD"), ("UP", "UP"), ("DOWN", "LEFT")])


def test_cli_json_png_and_skip_report(world, tmp_path):
    root, fg = world
    out_json, out_png = tmp_path / "out" / "m.json", tmp_path / "out" / "m.png"
    result = run_cli("eval-motion", "--data-dir", root, "--fgr2r", fg, "--rule", "paper", "--theta-e", "20",
                     "--json", out_json, "--png", out_png)
    assert result.exit_code == 0, result.output
    assert "1 instructions skipped" in result.output and "2 sub-instructions but 1 chunks" in result.output
    report = json.loads(out_json.read_text())
    assert report["theta_e_deg"] == 20.0 and report["first_move"]["accuracy"] == pytest.approx(5 / 7)
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    flat_help = " ".join(run_cli("eval-motion", "--help").output.replace("│", " ").split())
    for default in (MotionRule().theta_h_deg, MotionRule().theta_e_deg):
        assert f"(default {default:g}," in flat_help  # the help text states the real defaults
    bad = run_cli("eval-motion", "--data-dir", root, "--fgr2r", tmp_path / "nope.json")
    assert bad.exit_code == 1 and "FG-R2R file not found" in bad.output and "Traceback" not in bad.output
    bad = run_cli("eval-motion", "--data-dir", root, "--fgr2r", fg, "--rule", "fancy")
    assert bad.exit_code == 1 and "unknown motion rule" in bad.output


def test_val_seen_paper_rule_beats_reference(shared_data):
    graphs = shared_data / "connectivity"
    from syfis.world.graph import GraphStore

    store = GraphStore(graphs)
    fg = shared_data / "fgr2r" / "FGR2R_val_seen.json"
    paper = evaluate_fgr2r_file(fg, store, MotionRule()).to_dict()["first_move"]
    reference = evaluate_fgr2r_file(fg, store, MotionRule("reference")).to_dict()["first_move"]
    assert paper["accuracy"] > reference["accuracy"] + 0.15
    assert paper["macro_recall"] > reference["macro_recall"] + 0.15
    assert paper["accuracy"] > 0.48  # at least the simple wrap-aware 30° rule


def test_val_seen_spoken_rule_reaches_the_issue_targets(shared_data):
    from syfis.world.graph import GraphStore

    store = GraphStore(shared_data / "connectivity")
    fg = shared_data / "fgr2r" / "FGR2R_val_seen.json"
    spoken = evaluate_fgr2r_file(fg, store, MotionRule("spoken")).to_dict()["first_move"]
    goal = evaluate_fgr2r_file(fg, store, MotionRule("goal")).to_dict()["first_move"]
    assert spoken["accuracy"] >= 0.60 and spoken["macro_recall"] >= 0.58  # docs/motion.md
    assert spoken["accuracy"] > goal["accuracy"] and spoken["macro_recall"] > goal["macro_recall"]
