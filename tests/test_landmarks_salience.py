"""The nameability prior: counted by hand on a tiny world, derived byte-identically, read with a default."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import run_cli
from connectivity_helpers import write_graph, write_json

from syfis.errors import DataError
from syfis.landmarks.salience import instruction_words, load_nameability


def box(name: str, view: int, area: int = 100) -> dict:
    return {"name": name, "visible_pos": [view], "bbox2d": [[0, 0, area, 1]]}


@pytest.fixture
def tiny_world(tmp_path):
    """One corridor a -> b -> c along +y: every target view is the level view straight ahead (12)."""
    root = tmp_path / "world"
    write_graph(root / "connectivity", "s", {"a": (0, 0, 0), "b": (0, 2, 0), "c": (0, 4, 0)},
                [("a", "b"), ("b", "c")])
    write_json(root / "r2r" / "R2R_train.json", [{
        "scan": "s", "path_id": 1, "path": ["a", "b", "c"], "heading": 0.0, "distance": 4.0,
        "instructions": ["Walk past the couches and up the stairs.", "Go straight to the lamp.",
                         "Walk past the lamps and stop."]}])
    bbox = root / "reverie_bbox"
    # a: a couch ahead, a piano behind (not a target view); b: "Stair" ahead; c: a lamp and junk ahead
    write_json(bbox / "s_a.json", {"a": {"1": box("couch", 12), "2": box("piano", 18)}})
    write_json(bbox / "s_b.json", {"b": {"1": box("Stair", 12)}})
    write_json(bbox / "s_c.json", {"c": {"1": box("lamp", 12), "2": box("unknown#object", 12)}})
    return root


def test_nameability_counted_by_hand_and_derived_byte_identically(tiny_world, tmp_path):
    out = tmp_path / "n.json"
    args = ("vocab", "nameability", "--data-dir", tiny_world, "--prior-strength", "3")
    result = run_cli(*args, "--out", out)
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    # 3 instructions x {couch, stairs, lamp} in view; named: couch 1, stairs 1, lamp 2 ("lamps" folded);
    # pooled 4/9; lamp (2 + 3·4/9) / (3 + 3) = 0.555556, couch and stairs (1 + 4/3) / 6 = 0.388889
    assert data["labels"] == {"couch": {"in_view": 3, "named": 1, "nameability": 0.388889},
                              "lamp": {"in_view": 3, "named": 2, "nameability": 0.555556},
                              "stairs": {"in_view": 3, "named": 1, "nameability": 0.388889}}
    assert data["default"] == 0.444444 and data["source"]["instructions"] == 3
    assert run_cli(*args, "--out", tmp_path / "again.json").exit_code == 0
    assert (tmp_path / "again.json").read_bytes() == out.read_bytes()
    prior = load_nameability(out)
    assert prior["lamp"] == 0.555556 and prior["piano"] == prior.default == 0.444444
    assert "piano" not in prior and sorted(prior) == ["couch", "lamp", "stairs"]


def test_words_are_plural_folded():
    assert instruction_words("Walk past the couches, boxes and Stairs.") >= {"couch", "box", "stair", "walk"}


def test_the_shipped_prior_is_from_train_and_says_what_the_issue_measured():
    prior = load_nameability()
    source = json.loads(Path(prior.source).read_text())["source"]
    assert source["file"] == "R2R_train.json" and source["instructions"] == 14039
    assert prior["stairs"] > 0.6 and prior["piano"] > 0.5 and prior["dining table"] > 0.4
    assert max(prior["light"], prior["pillow"], prior["lamp"], prior["picture"]) < 0.05


def test_a_bad_file_is_refused(tmp_path):
    bad = write_json(tmp_path / "n.json", {"schema": "syfis.landmark_nameability/1",
                                           "labels": {"lamp": {"nameability": 2}}})
    with pytest.raises(DataError, match=r"n.json \[label 'lamp'\]: nameability must be a number in \[0, 1\]"):
        load_nameability(bad)
    with pytest.raises(DataError, match="not a nameability prior"):
        load_nameability(write_json(tmp_path / "m.json", {"labels": {}}))
