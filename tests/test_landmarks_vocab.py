"""The landmark vocabulary: its file format, how `syfis vocab landmarks` derives it, the shipped list."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import run_cli
from connectivity_helpers import write_json

from syfis.errors import DataError
from syfis.io.resources import read_stoplist
from syfis.landmarks.vocabulary import parse_vocabulary, read_vocabulary

VOCAB_DIR = Path(__file__).resolve().parents[1] / "vocab"


def test_synonym_lines_and_the_content_hash():
    vocab = parse_vocabulary(["# comment", "refrigerator, fridge", "", "door"])
    assert vocab.labels == ["refrigerator", "door"]
    assert vocab.synonyms == (("refrigerator", "fridge"), ("door",))
    assert vocab.digest() == parse_vocabulary(["refrigerator,fridge", "door  "]).digest()
    assert vocab.digest() != parse_vocabulary(["refrigerator", "door"]).digest()


def test_a_landmark_listed_twice_is_an_error():
    with pytest.raises(DataError, match="line 3.*'door' is listed twice"):
        parse_vocabulary(["door", "bed", "door,doorway"], "v.txt")


@pytest.fixture(scope="module")
def nlp():
    from syfis.motion.nlp import load_spacy

    return load_spacy(disable=("ner",))


def test_nouns_and_compounds_are_counted_and_stop_words_dropped(nlp):
    from syfis.landmarks import vocab_build

    stop = read_stoplist(VOCAB_DIR / "landmark_stoplist.txt")
    heads = read_stoplist(VOCAB_DIR / "landmark_head_stoplist.txt")
    texts = ["Walk past the dining room table and stop at the living room.",
             "Exit bedroom and turn left at the swimming pool.",
             "Go to the side table next to the stairs. Take two steps to the left of the stair."]
    forms = vocab_build.count_terms(texts, nlp, stop, heads)
    assert forms[("dining", "room", "table")] == {"dining room table": 1}
    assert forms[("living", "room")] == {"living room": 1}
    assert forms[("swimming", "pool")] == {"swimming pool": 1}
    assert forms[("side", "table")] == {"side table": 1}  # "side" is only stop-listed as a head
    assert forms[("stair",)] == {"stairs": 1, "stair": 1}
    assert not any("exit" in key or "left" in key or "step" in key for key in forms)  # mis-tag, direction
    # Two occurrences each ("table" heads both tables); equal counts sort alphabetically.
    entries = vocab_build.select_entries(forms, min_count=2)
    assert [(e.forms, e.count) for e in entries] == [(("stair", "stairs"), 2), (("table",), 2)]
    assert vocab_build.overlap(entries, ["Stairs", "oven"]) == {"landmarks": 2, "reference": 2, "shared": 1}


def test_the_shipped_vocabulary():
    vocab = read_vocabulary(VOCAB_DIR / "landmarks.txt")
    labels = set(vocab.labels)
    assert 300 <= len(vocab) <= 800
    assert {"stairs", "door", "kitchen", "bedroom", "couch", "living room", "dining table"} <= labels
    stop = {w.strip() for w in (VOCAB_DIR / "landmark_stoplist.txt").read_text().splitlines()
            if w.strip() and not w.startswith("#")}
    assert not labels & stop
    assert all(label == label.lower() for label in labels)


def test_cli_writes_the_vocabulary_and_reports_overlap(tmp_path):
    episodes = [{"scan": "s", "path_id": i, "path": ["a", "b"], "heading": 0.0, "distance": 1.0,
                 "instructions": ["Walk past the kitchen table and wait by the fridge.",
                                  "Go into the kitchen and stop at the fridge."]} for i in range(2)]
    r2r = write_json(tmp_path / "R2R_train.json", episodes)
    ref = tmp_path / "ref.txt"
    ref.write_text("fridge\noven\n")
    out = tmp_path / "landmarks.txt"
    result = run_cli("vocab", "landmarks", "--instructions", r2r, "--out", out, "--min-count", "2",
                     "--reference", ref)
    assert result.exit_code == 0, result.output
    vocab = read_vocabulary(out)
    # fridge 4 times; kitchen, kitchen table and table (the compound's head) twice each.
    assert vocab.labels == ["fridge", "kitchen", "kitchen table", "table"]
    assert "1 of our 4 landmarks" in result.output
