"""Room types from the objects around a viewpoint: the rule, the file's checks, the shipped map."""

from __future__ import annotations

import json

import pytest

from syfis.errors import DataError
from syfis.landmarks.canonical import load_canonical, parse_canonical
from syfis.landmarks.rooms import (
    load_room_map,
    named_rooms,
    parse_room_map,
    room_types_of_scan,
    viewpoint_label_weights,
)

MAP = {"schema": "syfis.room_types/1", "min_evidence": 0.1, "min_share": 0.5,
       "rooms": {"bathroom": {"names": ["bathroom"], "evidence": {"toilet": 3, "sink": 1}},
                 "kitchen": {"names": ["kitchen"], "evidence": {"stove": 3, "sink": 1}},
                 "living room": {"names": ["living room", "lounge"], "evidence": {"sofa": 2}}}}


def room_map(data=MAP, canon=None):
    return parse_room_map(json.dumps(data, indent=2), "rooms.json", canon)


def test_the_room_with_most_evidence_if_strong_and_clear_enough():
    rooms = room_map()
    # bathroom 0.2*3 + 0.1*1 = 0.7, kitchen 0.1*1 = 0.1: 0.7 >= 0.5 * 0.8
    assert rooms.scores({"toilet": 0.2, "sink": 0.1}) == pytest.approx({"bathroom": 0.7, "kitchen": 0.1})
    assert rooms.infer({"toilet": 0.2, "sink": 0.1, "chair": 5.0}) == "bathroom"
    assert rooms.infer({"sink": 0.05}) is None           # 0.05 < min_evidence 0.1
    assert rooms.infer({"toilet": 0.1, "stove": 0.1}) == "bathroom"  # a tie: alphabetical...
    assert rooms.infer({"toilet": 0.1, "stove": 0.12}) == "kitchen"  # 0.36 of 0.66 >= 0.5
    assert rooms.infer({"toilet": 0.1, "stove": 0.1, "sofa": 0.2}) is None  # 0.3 of 1.0 < 0.5
    assert rooms.infer({"chair": 1.0}) is None
    assert rooms.name("living room") == "living room"


def test_labels_summed_over_the_views_of_a_viewpoint_and_a_scan_in_one_pass():
    canon = parse_canonical(["map\tcommode\ttoilet", "drop\tunknown\tno object"])
    views = {0: (("toilet", "unknown"), (0.1, 0.5)), 12: (("commode", "sink"), (0.05, 0.2))}
    assert viewpoint_label_weights(views, canon) == pytest.approx({"toilet": 0.15, "sink": 0.2})
    assert room_types_of_scan({"a": {"toilet": 0.2}, "b": {}}, room_map()) == {"a": "bathroom", "b": None}


def test_group_names_stand_for_their_members():
    canon = parse_canonical(["group\tsofa\tsofa, couch"])
    assert room_map(canon=canon).infer({"couch": 0.1}) == "living room"


def test_room_names_in_words():
    rooms = room_map()
    assert named_rooms(["walk", "into", "the", "living", "room"], rooms) == {"living room"}
    words = ["pass", "the", "bathrooms", "and", "the", "lounge"]
    assert named_rooms(words, rooms) == {"bathroom", "living room"}
    assert named_rooms(["the", "living", "area"], rooms) == set()


def bad(change):
    data = json.loads(json.dumps(MAP))
    change(data)
    return data


@pytest.mark.parametrize(("text", "message"), [
    (json.dumps(bad(lambda d: d.update(colour=1)), indent=2),  # the last of 34 lines
     r"rooms.json \[line 34\]: unknown key 'colour'"),
    (json.dumps(bad(lambda d: d["rooms"]["kitchen"].update(smell=1)), indent=2),
     r"\[line 15\]: room 'kitchen': unknown key 'smell'"),
    ('{"schema": "syfis.room_types/1",\n "rooms": {"a": {"names": ["a"]},\n "a": {"names": ["b"]}}}',
     r"\[line 3\]: key 'a' is listed twice"),
    (json.dumps(bad(lambda d: d["rooms"]["kitchen"].update(names=["bathroom"])), indent=2),
     r"room name 'bathroom' is listed twice"),
    (json.dumps(bad(lambda d: d["rooms"]["kitchen"]["evidence"].update(stove=-1)), indent=2),
     r"strength of 'stove' must be a number"),
    ('{"schema": "syfis.room_types/1",\n "rooms": {', r"\[line 2\]: not valid JSON"),
])
def test_bad_maps_are_refused_with_file_and_line(text, message):
    with pytest.raises(DataError, match=message):
        parse_room_map(text, "rooms.json")


def test_a_label_that_is_not_canonical_is_an_unknown_key():
    canon = parse_canonical(["map\tcommode\ttoilet"])
    with pytest.raises(DataError, match=r"line \d+\]: room 'bathroom': unknown key 'commode'.*'toilet'"):
        room_map(bad(lambda d: d["rooms"]["bathroom"]["evidence"].update(commode=3)), canon)


def test_the_shipped_map_reads_against_the_shipped_canonical_labels():
    rooms = load_room_map(canon=load_canonical())
    assert {"bathroom", "bedroom", "kitchen", "living room", "dining room"} <= set(rooms.room_types)
    assert rooms.infer({"toilet": 0.3, "towel": 0.1}) == "bathroom"
    assert rooms.infer({"bed": 0.4, "nightstand": 0.1, "lamp": 0.2}) == "bedroom"
    assert rooms.infer({"couch": 0.3, "coffee table": 0.1}) == "living room"


def test_the_text_model_by_hand():
    from syfis.landmarks.rooms import RoomModel

    names = {"bathroom": ("bathroom",), "kitchen": ("kitchen",)}
    labels = {"toilet": {"bathroom": 2}, "sink": {"bathroom": 1, "kitchen": 1}, "stove": {"kitchen": 1}}
    model = RoomModel.from_counts(names, {"bathroom": 2, "kitchen": 1}, labels)
    # V = 3 labels, α = 1: P(·|bathroom) = (n + 1) / 6, P(·|kitchen) = (n + 1) / 5
    assert model.posterior({"toilet": 0.3})["bathroom"] == pytest.approx(
        (2 / 3 * 3 / 6) / (2 / 3 * 3 / 6 + 1 / 3 * 1 / 5))
    assert model.infer({"sink": 1.0}) == "bathroom"  # 0.625
    assert model.posterior({"stove": 1.0, "sink": 1.0})["kitchen"] == pytest.approx(
        (1 / 3 * 2 / 5 * 2 / 5) / (1 / 3 * 2 / 5 * 2 / 5 + 2 / 3 * 1 / 6 * 2 / 6))
    assert model.infer({"stove": 1.0}) == "kitchen"  # 0.545
    strict = RoomModel.from_counts(names, {"bathroom": 2, "kitchen": 1}, labels, min_posterior=0.6)
    assert strict.infer({"stove": 1.0}) is None
    assert model.infer({"piano": 1.0}) is None and model.infer({"toilet": 0.0}) is None


def test_vocab_rooms_fits_the_model_on_a_tiny_world_byte_identically(tmp_path):
    from conftest import run_cli
    from connectivity_helpers import write_graph, write_json

    from syfis.landmarks.rooms import load_room_model

    root = tmp_path / "world"
    write_graph(root / "connectivity", "s", {"a": (0, 0, 0), "b": (0, 2, 0)}, [("a", "b")])
    write_json(root / "r2r" / "R2R_train.json", [{
        "scan": "s", "path_id": 1, "path": ["a", "b"], "heading": 0.0, "distance": 2.0,
        "instructions": ["Walk ahead. Stop in the bathroom.", "Go to the bathroom and the kitchen.",
                         "Walk out of the kitchen; wait in the bathrooms"]}])
    write_json(root / "reverie_bbox" / "s_b.json", {"b": {"1": {"name": "toilet", "visible_pos": [3],
                                                                "bbox2d": [[0, 0, 10, 10]]}}})
    out = tmp_path / "m.json"
    result = run_cli("vocab", "rooms", "--data-dir", root, "--out", out)
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    # the second instruction's last sentence names two rooms: no example
    assert data["rooms"] == {"bathroom": 2} and data["labels"] == {"toilet": {"bathroom": 2}}
    assert run_cli("vocab", "rooms", "--data-dir", root, "--out", tmp_path / "n.json").exit_code == 0
    assert (tmp_path / "n.json").read_bytes() == out.read_bytes()
    assert load_room_model(out).infer({"toilet": 0.1}) == "bathroom"


def test_the_shipped_model_reads_and_knows_rooms():
    from syfis.landmarks.rooms import load_room_model

    model = load_room_model()
    assert model.infer({"toilet": 0.2, "bathtub": 0.1}) == "bathroom"
    assert model.infer({"bed": 0.3, "nightstand": 0.1}) == "bedroom"
    assert model.name("living room") == "living room"
