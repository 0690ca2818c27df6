"""spaCy motion-phrase extraction, the attribute-ruler fixes and `syfis vocab motion`."""

from __future__ import annotations

import json

import pytest
from conftest import run_cli

from syfis.errors import DataError, SyfisError
from syfis.motion.extract import extract_phrases, load_motion_pipeline, phrase_category, phrases_in_doc
from syfis.motion.nlp import DEFAULT_SPACY_MODEL, load_spacy
from syfis.motion.vocab import build_motion_vocab


@pytest.fixture(scope="module")
def nlp():
    return load_motion_pipeline(DEFAULT_SPACY_MODEL)


def _tok(doc, text):
    return next(t for t in doc if t.lower_ == text)


@pytest.mark.parametrize("sentence, verb, side", [
    ("Turn left.", "turn", "left"),
    ("Turn left at the bottom of the stairs.", "turn", "left"),
    ("Head right and go down the hall.", "head", "right"),
    ("Exit the room.", "exit", None),
])
def test_attribute_ruler_fixes_r2r_imperatives(nlp, sentence, verb, side):
    doc = nlp(sentence)
    v = _tok(doc, verb)
    assert v.pos_ == "VERB" and v.lemma_ == verb
    if side is not None:
        s = _tok(doc, side)
        assert s.lemma_ == side and s.pos_ != "VERB"  # a direction, not the verb *leave*


def test_the_small_model_needs_the_fixes():
    # The pitfalls docs/design.md §3 names, on the model as shipped: if these start passing, fixes are moot.
    raw = load_spacy(DEFAULT_SPACY_MODEL, disable=("ner",))
    doc = raw("Turn left. Head right.")
    assert _tok(doc, "left").lemma_ == "leave" or _tok(doc, "head").pos_ != "VERB"


def test_phrases_of_a_few_sentences(nlp):
    doc = nlp("Walk past the table and turn to your right. Take a left, go up the stairs and "
              "stop right in front of the door. Go back to the room you just left.")
    got = [(p.phrase, p.category) for p in phrases_in_doc(doc)]
    assert got == [("walk past", "FORWARD"), ("turn to your right", "RIGHT"), ("take a left", "LEFT"),
                   ("go up", "UP"), ("stop in", "STOP"), ("go back to", "FORWARD"), ("leave", "FORWARD")]
    assert phrase_category("descend") == "DOWN" and phrase_category("wait by") == "STOP"
    assert phrase_category("look at") is None  # not a motion verb


def test_counts_and_min_count(nlp, tmp_path):
    texts = ["Turn left and wait.", "turn left, then wait by the door.", "Turn left. Walk down the stairs."]
    ex = extract_phrases(texts, nlp, batch_size=2)
    assert ex.texts == 3 and ex.counts["turn left"] == 3 and ex.counts["wait"] == 1
    kept = ex.kept(2)
    assert kept["LEFT"] == [("turn left", 3)] and kept["STOP"] == [] and kept["DOWN"] == []
    assert ex.kept(1)["STOP"] == [("wait", 1), ("wait by", 1)]


def _r2r(path, instructions_per_episode):
    path.write_text(json.dumps([
        {"scan": "s", "path_id": i, "path": ["a", "b"], "heading": 0.0, "distance": 1.0, "instructions": ins}
        for i, ins in enumerate(instructions_per_episode)]))
    return path


def test_bad_input_is_a_clear_error(tmp_path):
    with pytest.raises(DataError, match="holds no instructions"):
        build_motion_vocab(_r2r(tmp_path / "none.json", []), DEFAULT_SPACY_MODEL)
    with pytest.raises(DataError, match=r"record 0.*empty instruction list"):
        build_motion_vocab(_r2r(tmp_path / "empty.json", [[]]), DEFAULT_SPACY_MODEL)
    with pytest.raises(SyfisError, match="pip install en-core-web-nonexistent"):
        build_motion_vocab(_r2r(tmp_path / "ok.json", [["Turn left."]]), "en_core_web_nonexistent")
    result = run_cli("vocab", "motion", "--instructions", tmp_path / "ok.json", "--spacy-model",
                     "en_core_web_nonexistent", "--out", tmp_path / "v.json")
    assert result.exit_code == 1 and "pip install" in result.output and "Traceback" not in result.output


def test_cli_writes_the_same_file_twice_and_compares_with_the_paper(tmp_path):
    src = _r2r(tmp_path / "R2R_train.json", [["Turn left and walk past the sofa. Stop at the door."],
                                              ["Turn left, go up the stairs and wait."]])
    out = tmp_path / "vocab" / "motion_verbs.json"
    result = run_cli("vocab", "motion", "--instructions", src, "--min-count", "1", "--out", out)
    assert result.exit_code == 0, result.output
    assert "131" in result.output and "26" in result.output  # the paper's FORWARD and STOP sizes
    first = out.read_bytes()
    doc = json.loads(first)
    left = [{"phrase": "turn left", "verb": "turn", "count": 2, "spatial": "towards"}]
    assert doc["categories"]["LEFT"] == left
    stop = {e["phrase"]: e["spatial"] for e in doc["categories"]["STOP"]}
    assert stop == {"stop at": "", "wait": "next to"}  # "stop at the door", "wait next to the door"
    assert doc["source"]["curation"]["file"] == "motion_curation.json"
    assert doc["source"]["min_count"] == 1 and doc["source"]["instructions"] == 2
    assert run_cli("vocab", "motion", "--instructions", src, "--min-count", "1", "--out", out,
                   "--overwrite").exit_code == 0
    assert out.read_bytes() == first


def test_the_curation_file_drops_and_overrides_and_a_rebuild_keeps_it(tmp_path):
    src = _r2r(tmp_path / "R2R_train.json", [["Make left and walk past the sofa, then wait."]])
    curation = tmp_path / "cur.json"
    curation.write_text(json.dumps({"schema": "syfis.motion_curation/1", "drop": {"walk past": "testing"},
                                    "spatial": {"wait": "beside"}}))
    out = tmp_path / "v.json"
    result = run_cli("vocab", "motion", "--instructions", src, "--min-count", "1", "--out", out,
                     "--curation", curation)
    assert result.exit_code == 0, result.output
    doc = json.loads(out.read_text())
    assert doc["categories"]["STOP"] == [{"phrase": "wait", "verb": "wait", "count": 1, "spatial": "beside"}]
    assert doc["categories"]["FORWARD"] == []
    dropped = [{"phrase": "walk past", "verb": "walk", "count": 1, "reason": "testing"}]
    assert doc["dropped"]["FORWARD"] == dropped
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"schema": "syfis.motion_curation/1", "spatial": {"wait": "Next  To"}}))
    result = run_cli("vocab", "motion", "--instructions", src, "--out", out, "--curation", bad, "--overwrite")
    assert result.exit_code == 1 and "'spatial' must be lowercase words" in result.output
