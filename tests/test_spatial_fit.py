"""Spatial words that fit the landmark (issue 19): relations, the vocabulary, the build's fit lists and draws.

Every expectation below is worked out by hand from the tiny vocabulary :data:`DOC`.
"""

from __future__ import annotations

import numpy as np
import pytest

from syfis.builder import assembly, draws
from syfis.builder.fit import ALL_FALLBACK, FITS, SAFE_FALLBACK, PhraseFit
from syfis.builder.verbs import PhraseIndex
from syfis.errors import DataError
from syfis.motion.spatial import (
    OBJECT_SAFE,
    SPATIAL_SCHEMA,
    SpatialVocab,
    label_nouns,
    relation,
)

DOC = {
    "schema": SPATIAL_SCHEMA,
    "kinds": {"room": ["in", "into", "towards"], "opening": ["through"], "surface": ["on"],
              "object": sorted(OBJECT_SAFE)},
    "nouns": {
        "kitchen": {"kind": "room", "fits": ["at", "enter", "in", "into", "past", "towards"]},
        "door": {"kind": "opening", "fits": ["past", "through", "towards"]},
        "kitchen counter": {"kind": "object", "fits": ["along", "past", "towards"]},
    },
}
BOOK = {
    "FORWARD": ["walk into", "go through", "walk past", "enter", "walk towards", "head towards"],
    "LEFT": ["turn left towards"],
    "UP": ["climb into"],
    "STOP": ["stop in", "stop next to", "wait at"],
}


def _index() -> PhraseIndex:
    vocab = SpatialVocab.from_doc(DOC)
    return PhraseIndex.build(list(BOOK), lambda c: BOOK[c], lambda p: p.split()[0], vocab)


@pytest.mark.parametrize("indicator,expected", [
    ("walk straight into", "into"), ("stop to the left of", "left of"), ("enter", "enter"),
    ("walk out of", "out of"), ("walk toward", "towards"), ("stop next to", "next to"),
    ("come to a stop at", "at"), ("turn left towards", "towards"), ("wait in front of", "in front of"),
])
def test_relation_is_the_final_preposition_or_the_transitive_verb(indicator, expected):
    assert relation(indicator) == expected


@pytest.mark.parametrize("label,expected", [
    ("kitchen counter", ("kitchen counter", "counter")), ("shelf with jars", ("shelf", "shelf")),
    ("stairs behind", ("stairs", "stairs")), ("stand / small table", ("stand", "stand")),
    ("window /w pictures", ("window", "window")), ("Living_Room", ("living room", "room")),
])
def test_label_nouns(label, expected):
    assert label_nouns(label) == expected


def test_vocab_resolves_compound_then_head_then_object():
    vocab = SpatialVocab.from_doc(DOC)
    assert vocab.noun_of("kitchen counter") == "kitchen counter"  # the compound wins over the head noun
    assert vocab.noun_of("kitchen counters") == "kitchen counter"  # a plural
    assert vocab.noun_of("doors") == "door"
    assert vocab.noun_of("front door") == "door"  # unknown compound: its head noun
    assert vocab.noun_of("chair") is None and vocab.kind("chair") == "object"
    assert vocab.fitting("chair") == OBJECT_SAFE
    assert vocab.fits("enter", "kitchen") and not vocab.fits("enter", "door")
    assert vocab.fits("go through", "glass door") and not vocab.fits("walk into", "chair")


def test_vocab_file_errors_name_the_fix(tmp_path):
    with pytest.raises(DataError, match="syfis vocab spatial"):
        SpatialVocab.from_doc({"schema": "other"})
    bad = {**DOC, "nouns": {"kitchen": {"kind": "cave", "fits": []}}}
    with pytest.raises(DataError, match="nouns.kitchen"):
        SpatialVocab.from_doc(bad)
    with pytest.raises(DataError, match="not found"):
        SpatialVocab.load(tmp_path / "missing.json")


def _names(index, fit, label, cat):
    s, n = fit.start[label, cat], fit.count[label, cat]
    return [index.phrases[p] for p in fit.flat[s:s + n]]


def test_fit_lists_by_hand():
    index = _index()
    labels = ["kitchen", "door", "chair"]
    fit = PhraseFit.build(index, labels, index.spatial)
    fwd, left, up, stop = (index.category_id(c) for c in ("FORWARD", "LEFT", "UP", "STOP"))
    # FORWARD sorted: enter, go through, head towards, walk into, walk past, walk towards
    assert _names(index, fit, 0, fwd) == ["enter", "head towards", "walk into", "walk past", "walk towards"]
    assert _names(index, fit, 1, fwd) == ["go through", "head towards", "walk past", "walk towards"]
    assert _names(index, fit, 2, fwd) == ["head towards", "walk past", "walk towards"]
    assert _names(index, fit, 2, left) == ["turn left towards"]
    # STOP: the kitchen takes "in" and "at"; no STOP phrase fits the door -> the object-safe ones
    assert _names(index, fit, 0, stop) == ["stop in", "wait at"]
    assert _names(index, fit, 1, stop) == ["stop next to", "wait at"]
    assert _names(index, fit, 2, stop) == ["stop next to", "wait at"]
    assert fit.level[1, stop] == SAFE_FALLBACK and fit.level[0, stop] == FITS
    # UP's only phrase ends in "into": it fits the kitchen; the door and the chair get it anyway
    assert _names(index, fit, 1, up) == ["climb into"] and fit.level[1, up] == ALL_FALLBACK
    assert fit.level[0, up] == FITS
    # positions: "walk past" is the 4th of the kitchen's FORWARD list, absent from nothing
    assert fit.positions(np.array([0]), np.array([index.phrases.index("walk past")]))[0] == 3
    assert fit.positions(np.array([2]), np.array([index.phrases.index("enter")]))[0] == -1


def test_without_a_vocabulary_every_phrase_fits():
    index = PhraseIndex.build(list(BOOK), lambda c: BOOK[c], lambda p: p.split()[0])
    fit = PhraseFit.build(index, ["chair"], None)
    assert (fit.level == FITS).all() and (fit.count[0] == index.count).all()


def _rows(num_traj, categories, labels, neg_labels):
    traj = np.repeat(np.arange(num_traj), len(categories))
    step = np.tile(np.arange(len(categories)), num_traj)
    cat = np.tile(np.array(categories), num_traj)
    lab = np.tile(np.array(labels), num_traj)
    neg = np.tile(np.array(neg_labels), (num_traj, 1))
    keys = draws.trajectory_keys(0, "train", [str(t) for t in range(num_traj)])
    return traj, step, cat, lab, neg, draws.step_streams(keys[traj], step)


def test_draws_fit_their_landmark_and_fallbacks_are_flagged():
    index = _index()
    labels = ["kitchen", "door", "chair"]
    fit = PhraseFit.build(index, labels, index.spatial)
    vocab = index.spatial
    fwd, stop = index.category_id("FORWARD"), index.category_id("STOP")
    # steps: FORWARD at the kitchen, FORWARD at the chair, STOP at the door, STOP at the kitchen
    traj, step, cat, lab, neg, streams = _rows(
        200, [fwd, fwd, stop, stop], [0, 2, 1, 0], [[2, 1, -1], [0, 1, 2], [2, 0, 1], [1, 2, -1]])
    v = assembly.draw_verbs(index, cat, traj, step, streams, 3, fit, lab, neg)
    door_stop = (cat == stop) & (lab == 1)
    for r in range(len(traj)):
        p, a = index.phrases[v.positive[r]], index.phrases[v.anchor[r]]
        if not door_stop[r]:
            assert vocab.fits(p, labels[lab[r]]) and vocab.fits(a, labels[lab[r]]), (p, a, labels[lab[r]])
        assert p.split()[0] != a.split()[0]
        for i in range(3):
            if neg[r, i] >= 0 and not (cat[r] == stop and neg[r, i] == 1):
                assert vocab.fits(index.phrases[v.negatives[r, i]], labels[neg[r, i]])
    # the door's STOP is the only fallback list: its positives, and the STOP negatives at the door
    assert (v.positive_fallback == door_stop).all()
    expected_neg = (cat[:, None] == stop) & (neg == 1)
    assert (v.negative_fallback == expected_neg).all()
    # no repeated phrase inside a trajectory's FORWARD rows: kitchen and chair lists share 3 phrases
    for t in range(200):
        rows = np.flatnonzero((traj == t) & (cat == fwd))
        assert v.positive[rows[0]] != v.positive[rows[1]]


def test_positive_cycles_through_its_list_before_repeating():
    index = _index()
    fit = PhraseFit.build(index, ["chair"], index.spatial)
    fwd = index.category_id("FORWARD")
    traj, step, cat, lab, neg, streams = _rows(100, [fwd] * 6, [0] * 6, [[-1]] * 6)
    v = assembly.draw_verbs(index, cat, traj, step, streams, 0, fit, lab, np.zeros((len(traj), 0), np.int64))
    for t in range(100):
        picks = [index.phrases[x] for x in v.positive[traj == t]]
        # the chair's FORWARD list: head towards, walk past, walk towards; two full cycles
        assert sorted(picks[:3]) == sorted(picks[3:]) == ["head towards", "walk past", "walk towards"]


def test_build_counts_the_object_safe_fallback(tmp_path):
    """A spatial vocabulary in which every landmark takes only "into": FORWARD's "walk into"-like phrases
    fit, no phrase of the other categories does, so they fall back to object-safe ones and are counted."""
    import json
    import shutil

    import pyarrow.parquet as pq
    from conftest import run_cli

    from syfis.io.resources import vocab_dir
    from syfis.motion.spatial import SPATIAL_FILE

    vocab = tmp_path / "vocab"
    vocab.mkdir()
    for name in ("motion_verbs.json", "motion_supplement.json"):
        shutil.copy(vocab_dir() / name, vocab / name)
    kinds = {k: ["into"] for k in ("room", "opening", "surface", "object")}
    only_into = {"schema": SPATIAL_SCHEMA, "kinds": kinds, "nouns": {}}
    (vocab / SPATIAL_FILE).write_text(json.dumps(only_into), encoding="utf-8")
    out = tmp_path / "out"
    # the paper rule: every row has a landmark the fit filter judges (the default rule's motion-only rows
    # have none, and its stairs / room rows take phrases of their own)
    result = run_cli("build", "--split", "val_unseen", "--out", out, "--phrases", vocab / "motion_verbs.json",
                     "--landmark-rule", "paper")
    assert result.exit_code == 0, result.output
    rows = pq.read_table(out / "data" / "val_unseen-00000-of-00001.parquet").to_pylist()
    forward = [r for r in rows if r["category"] == "FORWARD"]
    other = [r for r in rows if r["category"] != "FORWARD"]
    assert forward and other
    assert all(relation(r["verb"]) == "into" for r in forward)
    assert all(relation(r["verb"]) in OBJECT_SAFE for r in other)
    # every positive, anchor and negative of the other categories came from the fallback list
    expected = sum(1 + (r["anchor"] is not None) + len(r["negatives"]) for r in other)
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["splits"]["val_unseen"]["phrase_fallback"] == expected
    assert f"(fallback) {expected:,}" in result.output


def test_verbs_of_passage_fit_no_object():
    """"exit to the chair": "to" suits any object, "exit" does not; the kitchen (a room) takes it."""
    vocab = SpatialVocab.from_doc(DOC)
    assert not vocab.fits("exit to", "chair") and vocab.fits("walk to", "chair")
    assert vocab.fits("exit into", "kitchen") and not vocab.fits("exit into", "chair")
    book = {"FORWARD": ["exit to", "walk to", "enter"]}
    index = PhraseIndex.build(list(book), lambda c: book[c], lambda p: p.split()[0], vocab)
    fit = PhraseFit.build(index, ["chair", "door"], vocab)
    assert _names(index, fit, 0, 0) == ["walk to"] and fit.level[0, 0] == FITS
    # the door takes none of them ("to" is not among its relations in DOC): the object-safe fallback,
    # which leaves out the verb of passage
    assert _names(index, fit, 1, 0) == ["walk to"] and fit.level[1, 0] == SAFE_FALLBACK


def test_anchor_block_skip_equals_the_search():
    """The anchor's fast path (the positive's verb is one block of the list) draws what the search draws."""
    from dataclasses import replace

    index = _index()
    fit = PhraseFit.build(index, ["kitchen", "door", "chair"], index.spatial)
    assert fit.verb_skip is not None
    slow = replace(fit, verb_skip=None)
    cats = [index.category_id(c) for c in ("FORWARD", "STOP", "FORWARD", "LEFT")]
    traj, step, cat, lab, neg, streams = _rows(300, cats, [0, 1, 2, 0], [[1, 2, 0]] * 4)
    a = assembly.draw_verbs(index, cat, traj, step, streams, 3, fit, lab, neg)
    b = assembly.draw_verbs(index, cat, traj, step, streams, 3, slow, lab, neg)
    assert (a.anchor == b.anchor).all() and (a.negatives == b.negatives).all()
    # a verb whose phrases are not contiguous (verb_of is not the first word) takes the search
    split = PhraseIndex.build(["FORWARD"], lambda c: ["go past", "head to", "walk to"],
                              lambda p: "go" if p != "head to" else "head")
    assert PhraseFit.build(split, ["chair"], index.spatial).verb_skip is None


def test_anchor_falls_back_to_another_verb_when_none_fits():
    """Of these only "walk past" fits the door (DOC: past, through, towards): the anchor takes another
    verb's object-safe phrase ("head to"), and with none of those any other verb ("go into"); counted.
    The kitchen fits "walk past" and "go into": a fitting anchor, no fallback."""
    vocab = SpatialVocab.from_doc(DOC)
    for book, expected in (({"FORWARD": ["walk past", "go into", "head to"]}, "head to"),
                           ({"FORWARD": ["walk past", "go into"]}, "go into")):
        index = PhraseIndex.build(list(book), lambda c, b=book: b[c], lambda p: p.split()[0], vocab)
        fit = PhraseFit.build(index, ["door", "kitchen"], vocab)
        traj, step, cat, lab, neg, streams = _rows(50, [0], [0], [[-1]])
        v = assembly.draw_verbs(index, cat, traj, step, streams, 1, fit, lab, neg)
        assert {index.phrases[p] for p in v.positive} == {"walk past"}
        assert {index.phrases[a] for a in v.anchor} == {expected} and v.anchor_fallback.all()
        assert not v.positive_fallback.any() and v.fallbacks() == 50
        kitchen = np.ones_like(lab)
        w = assembly.draw_verbs(index, cat, traj, step, streams, 1, fit, kitchen, neg)
        assert w.fallbacks() == 0
        assert {(index.phrases[p], index.phrases[a]) for p, a in zip(w.positive, w.anchor, strict=True)} \
            <= {("walk past", "go into"), ("go into", "walk past")}
