"""Motion indicator + spatial indicator + landmark: the rule, the curation, the committed data, the rows."""

from __future__ import annotations

import json

import pyarrow.parquet as pq
import pytest
from conftest import run_cli
from test_build_pipeline import write_world

from syfis.errors import DataError
from syfis.motion import CATEGORIES, PhraseBook
from syfis.motion.phrasebook import default_vocab_dir
from syfis.motion.phrasing import CURATION_FILE, Curation, derive_spatial, phrase_entries
from syfis.motion.vocab import dumps_vocab


@pytest.mark.parametrize("phrase, category, spatial", [
    ("turn left", "LEFT", "towards"),  # "turn left towards the sofa"
    ("take a right", "RIGHT", "towards"),
    ("walk past", "FORWARD", ""),  # already ends in its spatial indicator
    ("go into", "FORWARD", ""),
    ("enter", "FORWARD", ""),  # the landmark is the object: "enter the kitchen"
    ("walk out", "FORWARD", "of"),  # "walk out of the bedroom"
    ("walk", "FORWARD", "towards"),
    ("go up", "UP", "towards"),
    ("stop", "STOP", "next to"),
    ("stop in", "STOP", ""),  # "stop in the kitchen"
    ("wait to the right", "STOP", "of"),  # "wait to the right of the flowerpot"
])
def test_rule_spatial_indicators(phrase, category, spatial):
    assert derive_spatial(phrase, category).spatial == spatial


@pytest.mark.parametrize("phrase, category", [
    ("stop in between", "STOP"),  # one landmark cannot be "between"
    ("walk between", "FORWARD"),
    ("stop right", "STOP"),  # "stop right at": an intensifier
    ("walk in", "FORWARD"),  # "walk in the kitchen" is a place, "walk into" is kept
])
def test_rule_drops_what_is_no_motion_indicator(phrase, category):
    result = derive_spatial(phrase, category)
    assert result.spatial is None and result.reason


def test_phrases_that_would_read_alike_keep_the_literal_one():
    entries = [{"phrase": "walk", "verb": "walk", "count": 90}, {"phrase": "walk towards", "verb": "walk",
                                                                   "count": 40},
               {"phrase": "make left", "verb": "make", "count": 5}]
    curation = Curation({"make left": "no article"}, {})
    kept, dropped = phrase_entries(entries, "FORWARD", curation)
    assert kept == [{"phrase": "walk towards", "verb": "walk", "count": 40, "spatial": ""}]
    assert [(d["phrase"], d["reason"]) for d in dropped] == [
        ("walk", "reads as 'walk towards', as the phrase 'walk towards' does"), ("make left", "no article")]


def test_a_file_without_the_field_gets_the_rule_and_a_bad_field_is_an_error(tmp_path):
    path = tmp_path / "v.json"
    path.write_text(json.dumps({"categories": {"LEFT": ["turn left"], "STOP": [
        {"phrase": "stop", "verb": "stop", "spatial": "by"}]}}))
    book = PhraseBook.load(path, supplement=tmp_path / "none.json")
    assert book.indicators("LEFT") == ["turn left towards"] and book.indicators("STOP") == ["stop by"]
    path.write_text(json.dumps({"categories": {"STOP": [{"phrase": "stop", "spatial": "By "}]}}))
    with pytest.raises(DataError, match=r"category STOP entry 0.*'spatial' must be lowercase words"):
        PhraseBook.load(path, supplement=tmp_path / "none.json")


def test_committed_vocab_gives_every_phrase_its_indicator_and_keeps_its_curation():
    folder = default_vocab_dir()
    doc = json.loads((folder / "motion_verbs.json").read_text(encoding="utf-8"))
    assert doc["source"]["curation"]["file"] == CURATION_FILE
    curation = Curation.read(folder / CURATION_FILE)
    for category in CATEGORIES:
        for entry in doc["categories"][category]:
            assert isinstance(entry["spatial"], str), entry
        # The committed file is what the rule + curation make of all mined phrases (kept and dropped).
        mined = sorted([{k: v for k, v in e.items() if k not in ("spatial", "reason")}
                        for e in doc["categories"][category] + doc["dropped"][category]],
                       key=lambda e: (-e["count"], e["phrase"]))
        kept, dropped = phrase_entries(mined, category, curation)
        assert kept == doc["categories"][category]
        assert sorted(d["phrase"] for d in dropped) == sorted(d["phrase"] for d in doc["dropped"][category])
    assert dumps_vocab(doc) == (folder / "motion_verbs.json").read_text(encoding="utf-8")
    book = PhraseBook.load()
    assert "turn left towards" in book.indicators("LEFT") and "walk past" in book.indicators("FORWARD")
    assert "stop next to" in book.indicators("STOP") and "enter" in book.indicators("FORWARD")
    assert "wait to the right of" in book.indicators("STOP")
    for bad in ("make left", "take right", "stop in between", "stop right", "follow by"):
        assert not any(bad in book.phrases(c) for c in CATEGORIES), bad
    for category in CATEGORIES:  # still enough verbs for a positive, an anchor and three negatives
        assert len({book.verb_of(p) for p in book.indicators(category)}) >= 5, category


def test_built_rows_read_motion_spatial_the_landmark(tmp_path):
    root = write_world(tmp_path / "w")
    phrases = tmp_path / "verbs.json"
    phrases.write_text(json.dumps({"categories": {
        "FORWARD": [{"phrase": "walk past", "verb": "walk", "spatial": ""},
                    {"phrase": "head", "verb": "head", "spatial": "towards"}],
        "LEFT": [{"phrase": "turn left", "verb": "turn", "spatial": "towards"}],
        "STOP": [{"phrase": "stop", "verb": "stop", "spatial": "next to"},
                 {"phrase": "wait to the right", "verb": "wait", "spatial": "of"}]}}))
    out = tmp_path / "o"
    result = run_cli("build", "--split", "train", "--data-dir", root, "--landmark-table",
                     root / "table.parquet", "--phrases", phrases, "--negatives", "1", "--out", out)
    assert result.exit_code == 0, result.output
    rows = {(r["traj_id"], r["step"]): r for r in
            pq.read_table(out / "data" / "train-00000-of-00001.parquet").to_pylist()}
    forward, stop, left = rows["7", 0], rows["7", 2], rows["3", 1]
    assert {forward["positive"], forward["anchor"]} == {"walk past the sofa", "head towards the sofa"}
    assert forward["verb"] in ("walk past", "head towards")
    assert left["positive"] == "turn left towards the sink" and left["verb"] == "turn left towards"
    assert {stop["positive"], stop["anchor"]} == {"stop next to the window",
                                                  "wait to the right of the window"}
    assert stop["negatives"][0]["text"] in ("stop next to the plant", "wait to the right of the plant")
