"""`syfis vocab spatial`: relations counted from a spaCy parse, the keep rule, kinds, drops, the file."""

from __future__ import annotations

import json
from collections import Counter

import pytest
from conftest import run_cli

from syfis.errors import DataError
from syfis.motion.extract import load_motion_pipeline
from syfis.motion.nlp import DEFAULT_SPACY_MODEL
from syfis.motion.spatial import OBJECT_SAFE, SPATIAL_CURATION_SCHEMA, SpatialVocab
from syfis.motion.spatial_extract import relations_in_doc
from syfis.motion.spatial_vocab import SpatialCuration, noun_entries


@pytest.fixture(scope="module")
def nlp():
    return load_motion_pipeline(DEFAULT_SPACY_MODEL)


@pytest.mark.parametrize("text,expected", [
    ("Walk into the kitchen and stop next to the chair.", [("kitchen", "into"), ("chair", "next to")]),
    ("Exit the bedroom through the doorway.", [("bedroom", "exit"), ("doorway", "through")]),
    ("Walk out of the room and wait in front of the fridge.",
     [("room", "out of"), ("fridge", "in front of")]),
    ("Walk past the dining table.", [("table", "past"), ("dining table", "past")]),
    ("Go up the stairs.", [("stair", "up")]),
    # "on the wall" hangs on the noun "picture", not on a motion verb: not counted
    ("The picture on the wall is big.", []),
])
def test_relations_governed_by_motion_verbs(nlp, text, expected):
    pairs = [(n, r) for n, r in relations_in_doc(nlp(text)) if n not in ("front",)]
    assert pairs == expected


CURATION = SpatialCuration(
    kind_relations={"room": ["in", "into", "to"], "opening": ["through"], "surface": ["on"], "object": []},
    kind_of={"kitchen": "room", "pantry": "room", "door": "opening"},
    drop={"door": {"into": "bumping into it"}},
)


def test_keep_rule_kinds_and_drops_by_hand():
    counts = {
        # 40 mentions: learned. "into" 30 kept; "with" is no relation; "behind" 2 < min_count 3 dropped
        "kitchen": Counter({"into": 30, "across": 5, "behind": 2, "with": 9, "to": 3}),
        # 25 mentions: learned; "into" is dropped by the curation
        "door": Counter({"through": 20, "into": 5}),
        # 4 mentions: rare, so its kind's whole list too
        "pantry": Counter({"into": 4}),
        # an object with only object-safe relations: not listed (the default says it)
        "lamp": Counter({"past": 30}),
        "chair": Counter({"past": 20, "around": 10}),
    }
    nouns, dropped = noun_entries(counts, CURATION, stop=set(), head_stop=set(), min_count=3, min_share=0.05,
                                  learn_min=20)
    # kitchen: 40 relation mentions (30+5+2+3); kept into, across, to ("to" 3 >= 3 and >= 5 % of 40 = 2)
    assert nouns["kitchen"]["mentions"] == 40 and nouns["kitchen"]["learned"]
    # a learned room takes only the object-safe part of the room list ("to") beside what R2R says
    assert nouns["kitchen"]["fits"] == ["across", "into", "to"]
    assert nouns["door"]["fits"] == ["through"] and dropped == {"door": {"into": "bumping into it"}}
    assert nouns["pantry"]["fits"] == ["in", "into", "to"] and not nouns["pantry"]["learned"]
    assert "lamp" not in nouns
    assert set(nouns["chair"]["fits"]) == OBJECT_SAFE | {"around"}
    assert list(nouns) == ["kitchen", "chair", "door", "pantry"]  # by mentions: 40, 30, 25, 4


def test_curation_errors(tmp_path):
    bad = tmp_path / "c.json"
    bad.write_text(json.dumps({"schema": SPATIAL_CURATION_SCHEMA, "kinds": {"room": {}}}))
    with pytest.raises(DataError, match="kinds"):
        SpatialCuration.read(bad)
    kinds = {k: {"relations": [], "nouns": []} for k in ("room", "opening", "surface", "object")}
    kinds["room"]["relations"] = ["betwixt"]
    bad.write_text(json.dumps({"schema": SPATIAL_CURATION_SCHEMA, "kinds": kinds}))
    with pytest.raises(DataError, match="betwixt"):
        SpatialCuration.read(bad)


def test_cli_rebuilds_the_same_file(tmp_path):
    src = tmp_path / "R2R_train.json"
    texts = ["Walk into the kitchen and stop next to the chair.",
             "Go into the kitchen, walk around the chair.", "Walk around the chair and enter the kitchen."]
    src.write_text(json.dumps([{"scan": "s", "path_id": i, "path": ["a", "b"], "heading": 0.0,
                                "distance": 1.0, "instructions": [t]} for i, t in enumerate(texts)]))
    out = tmp_path / "landmark_spatial.json"
    args = ("vocab", "spatial", "--instructions", src, "--out", out, "--min-count", "1", "--learn-min", "1")
    result = run_cli(*args)
    assert result.exit_code == 0, result.output
    first = out.read_bytes()
    vocab = SpatialVocab.load(out)
    assert vocab.fits("walk into", "kitchen") and vocab.fits("enter", "kitchen")
    assert vocab.fits("walk around", "chair") and not vocab.fits("walk into", "chair")
    assert json.loads(first)["source"]["instructions"] == 3
    assert run_cli(*args, "--overwrite").exit_code == 0 and out.read_bytes() == first


def test_committed_file_covers_every_phrase_relation():
    """Every relation of the dictionary's indicators is one the vocabulary can decide."""
    from syfis.io.resources import vocab_dir
    from syfis.motion import CATEGORIES, PhraseBook
    from syfis.motion.spatial import relation
    from syfis.motion.spatial_vocab import RELATIONS

    book = PhraseBook.load()
    assert {relation(i) for c in CATEGORIES for i in book.indicators(c)} <= RELATIONS
    vocab = SpatialVocab.load(vocab_dir() / "landmark_spatial.json")
    assert vocab.fits("walk into", "kitchen") and vocab.fits("go through", "doorway")
    assert not vocab.fits("walk into", "chair") and not vocab.fits("stop in", "picture")
    assert vocab.fits("walk past", "hunting trohpy")  # a label no one wrote: an object
