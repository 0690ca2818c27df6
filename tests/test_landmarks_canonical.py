"""Canonical landmark labels: the spelling rules, the curated table, its errors, the shipped file."""

from __future__ import annotations

import pytest

from syfis.errors import DataError
from syfis.landmarks.canonical import clean_label, load_canonical, parse_canonical

TABLE = ["# comment", "map\tsofa couch\tsofa", "map\ttrohpy\ttrophy", "map\tstair\tstairs",
         "drop\tunknown\tnames no object", "group\tstairs\tstairs, steps, staircase",
         "group\tsofa\tsofa, couch"]


@pytest.mark.parametrize(("raw", "clean"), [
    ("coffee#table", "coffee table"), ("wainscotting \\other room", "wainscotting"),
    ("floor / room above", "floor"), ("handrail /otherroom", "handrail"), ("chair /w clutter", "chair"),
    ("table w/ clutter", "table"), ("shelf with jars", "shelf"), ("art / statue", "art"),
    ("t.v", "tv"), ("c;lothes hangers", "clothes hangers"), ("window5", "window"),
    ("towels (rolled)", "towels"), ("chandelier?", "chandelier"), ("/otherroom", ""),
])
def test_spelling_rules(raw, clean):
    assert clean_label(raw) == clean


def test_map_drop_group_and_the_counts_of_what_changed():
    canon = parse_canonical(TABLE, "t.tsv")
    assert canon.canonical("Sofa#Couch") == "sofa"
    assert canon.canonical("hunting trohpy") == "hunting trohpy"  # the table maps whole labels only
    assert canon.canonical("trohpy") == "trophy"
    assert canon.canonical("unknown / other room") is None
    assert canon.drop_reason("unknown / other room") == "names no object"
    assert canon.drop_reason("stair") == ""
    assert canon.canonical("chair") == "chair"
    assert canon.group("couch") == canon.group("sofa") == "sofa"
    assert canon.group(canon.canonical("stair")) == canon.group("staircase") == "stairs"
    assert canon.group("chair") == "chair"
    canon.canonical("chair")  # a label met twice counts once
    assert canon.counts.counts == {"mapped": 3, "dropped: names no object": 1, "unchanged": 2}
    report = canon.report({"stair": 10, "chair": 3, "unknown": 2, "t.v": 1})
    assert report.counts == {"mapped": 10, "unchanged": 3, "dropped: names no object": 2, "spelling": 1}


def test_map_chains_are_followed():
    canon = parse_canonical(["map\ta\tb", "map\tb\tc"])
    assert canon.canonical("a") == "c"


@pytest.mark.parametrize(("lines", "message"), [
    (["map\ta\tb", "rename\tx\ty"], r"t.tsv \[line 2\]: unknown key 'rename'"),
    (["map\ta\tb", "", "drop\ta\tno"], r"\[line 3\]: label 'a' is listed twice \(first on line 1\)"),
    (["map\ta\tb", "map\tb\tc", "map\tc\ta"], r"\[line 1\]: the map has a cycle: a -> b -> c -> a"),
    (["map\ta\tb", "group\tb\tb, a"], r"\[line 2\]: group member 'a' is not canonical"),
    (["group\tx\tx, y", "group\tz\tz, y"], r"\[line 2\]: label 'y' is in two groups"),
    (["map\ta"], r"\[line 1\]: expected 3 tab-separated fields"),
])
def test_bad_tables_are_refused_with_file_and_line(lines, message):
    with pytest.raises(DataError, match=message):
        parse_canonical(lines, "t.tsv")


def test_the_shipped_table_cleans_the_labels_the_issue_names():
    canon = load_canonical()
    assert canon.canonical("hunting trohpy") == "hunting trophy"
    assert canon.canonical("whineshelf") == "wine shelf"
    assert canon.canonical("unkown object") is None
    assert canon.canonical("chair /w clutter") == "chair"
    assert canon.canonical("wainscotting \\other room") == "wainscotting"
    assert canon.canonical("floor / room above") == "floor"
    for a, b in [("sofa", "couch"), ("picture", "painting"), ("stairs", "staircase"), ("stair", "steps")]:
        assert canon.group(canon.canonical(a)) == canon.group(canon.canonical(b))
    assert canon.group("chair") != canon.group("sofa")
