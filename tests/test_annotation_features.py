"""`syfis features --from-annotations` (issue 27 item 1): oracle per-view features from REVERIE boxes on a
hand-made three-viewpoint scan, every expected row worked out by hand from the layout of
syfis/encode/annotations.py; the real 90 scans when ../shared/data is there."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import run_cli
from connectivity_helpers import write_graph, write_json

from syfis.data.datadir import DataDir
from syfis.encode.annotations import (
    KIND,
    AnnotationFeatureRun,
    HashedLabels,
    WordEmbeddingLabels,
    annotations_dir,
    scan_features,
)
from syfis.errors import DataError
from syfis.features.stores import open_features
from syfis.landmarks.annotations import AnnotationsDetector
from syfis.landmarks.canonical import load_canonical
from syfis.landmarks.rooms import load_room_map
from syfis.text.tokenizer import WordTokenizer

DIM = 8


def obj(name: str, views: list[int], boxes: list[list[float]]) -> dict:
    return {"name": name, "visible_pos": views, "bbox2d": boxes}


def tiny(root: Path, with_boxes: bool = True) -> DataDir:
    """Scan s: a at the origin, b 2 m north (level), c 2 m east and 1 m up (a stair climb: 26.6°).
    a: bed in view 12 (a quarter of the image), lamp filling view 13, a chair seen in no view;
    b: toilet in view 0 (half), sink in view 1 (a quarter); c has no annotation file."""
    write_graph(root / "connectivity", "s", {"a": (0, 0, 0), "b": (0, 2, 0), "c": (2, 0, 1)},
                [("a", "b"), ("a", "c")])
    if with_boxes:
        write_json(root / "reverie_bbox" / "s_a.json", {"a": {
            "1": obj("bed", [12], [[0, 0, 320, 240]]), "2": obj("lamp", [13], [[0, 0, 640, 480]]),
            "3": obj("chair", [], [])}})
        write_json(root / "reverie_bbox" / "s_b.json", {"b": {
            "1": obj("toilet", [0], [[0, 0, 640, 240]]), "2": obj("sink", [1], [[0, 0, 320, 240]])}})
    return DataDir.open(root)


def mean(labels: HashedLabels, pairs: dict[str, float]) -> np.ndarray:
    return sum(w * labels.vector(n) for n, w in pairs.items()) / sum(pairs.values())


@pytest.fixture
def built(tmp_path):
    data = tiny(tmp_path)
    labels = HashedLabels(DIM, seed=0)
    run = AnnotationFeatureRun()
    feats = scan_features(data.graphs()["s"], AnnotationsDetector(annotations_dir(data)), labels, run)
    return feats, labels, run


def test_view_block_is_the_view_and_half_its_horizontal_neighbours(built):
    feats, labels, _ = built
    a = feats["s_a"]
    np.testing.assert_allclose(a[12, :DIM], mean(labels, {"bed": 0.25, "lamp": 0.5}), atol=1e-6)
    np.testing.assert_allclose(a[13, :DIM], mean(labels, {"lamp": 1.0, "bed": 0.125}), atol=1e-6)
    np.testing.assert_allclose(a[14, :DIM], labels.vector("lamp"), atol=1e-6)
    np.testing.assert_allclose(a[23, :DIM], labels.vector("bed"), atol=1e-6)  # 12's other neighbour
    assert not a[0, :DIM].any() and not a[25, :DIM].any()  # another elevation row sees nothing


def test_a_view_facing_a_neighbour_shows_what_lies_there(built):
    feats, labels, _ = built
    a = feats["s_a"]
    # a -> b: heading 0, level: pointId 12; b's objects with their largest area share, no climb
    np.testing.assert_allclose(a[12, DIM:2 * DIM], mean(labels, {"toilet": 0.5, "sink": 0.25}), atol=1e-6)
    assert a[12, 3 * DIM:].tolist() == [0.0, 0.0]
    # a -> c: heading 90°, elevation 26.6° (up row): pointId 27; c has no objects, so what lies one move
    # further (a's, × 0.5; the unseen chair 0.01) and the stairs (0.5); the edge goes up
    beyond = {"bed": 0.125, "lamp": 0.5, "chair": 0.005, "stairs": 0.5}
    np.testing.assert_allclose(a[27, DIM:2 * DIM], mean(labels, beyond), atol=1e-6)
    assert a[27, 3 * DIM:].tolist() == [1.0, 0.0]
    # c -> a: heading 270°, down row: pointId 9, the edge goes down; b -> a: heading 180°: pointId 18
    c, b = feats["s_c"], feats["s_b"]
    at_a = {"bed": 0.25, "lamp": 1.0, "chair": 0.01}
    np.testing.assert_allclose(c[9, DIM:2 * DIM], mean(labels, {**at_a, "stairs": 0.5}), atol=1e-6)
    assert c[9, 3 * DIM:].tolist() == [0.0, 1.0]
    np.testing.assert_allclose(b[18, DIM:2 * DIM], mean(labels, at_a), atol=1e-6)
    assert not a[12, 2 * DIM:3 * DIM].any()  # no room map given: no room


def test_missing_annotation_file_is_zero_and_counted(built):
    feats, _, run = built
    assert run.missing == ["s_c"]
    assert not feats["s_c"][:, :DIM].any()  # c's own views: nothing annotated
    assert (run.viewpoints, run.candidates, run.candidates_nonzero, run.climbing_edges) == (3, 4, 4, 2)


def test_room_of_the_neighbour_in_its_label_vector(tmp_path):
    data = tiny(tmp_path)
    labels = HashedLabels(DIM)
    run = AnnotationFeatureRun()
    canon = load_canonical()
    feats = scan_features(data.graphs()["s"], AnnotationsDetector(annotations_dir(data)), labels, run,
                          canon, load_room_map(canon=canon))
    # b: toilet 0.5 × 3 + sink 0.25 × 1 of bathroom evidence -> "bathroom"
    np.testing.assert_allclose(feats["s_a"][12, 2 * DIM:3 * DIM], labels.vector("bathroom"), atol=1e-6)


def test_hashed_vectors_are_seeded_unit_means_of_word_vectors():
    h = HashedLabels(16, seed=1)
    np.testing.assert_allclose(HashedLabels(16, seed=1).vector("coffee table"), h.vector("coffee table"))
    assert not np.allclose(HashedLabels(16, seed=2).vector("bed"), h.vector("bed"))
    both = h.word("coffee") + h.word("table")
    np.testing.assert_allclose(h.vector("coffee#table"), both / np.linalg.norm(both), atol=1e-6)


def test_word_embedding_labels_share_the_instruction_words_vectors():
    tok = WordTokenizer.build(["walk past the bed to the coffee table"])
    matrix = np.arange(len(tok) * 4, dtype=np.float64).reshape(len(tok), 4) % 7 + 1
    labels = WordEmbeddingLabels(tok, matrix, "test")
    bed = matrix[tok.pieces("bed")[0]]
    np.testing.assert_allclose(labels.vector("bed"), bed / np.linalg.norm(bed), atol=1e-6)
    pair = matrix[tok.pieces("coffee")[0]] + matrix[tok.pieces("table")[0]]
    np.testing.assert_allclose(labels.vector("coffee table"), pair / np.linalg.norm(pair), atol=1e-6)
    labels.vector("zebra")
    assert labels.unknown == {"zebra"}


def test_cli_writes_the_store_layout_with_oracle_attributes(tmp_path):
    tiny(tmp_path / "d")
    out = tmp_path / "ann.h5"
    result = run_cli("features", "--from-annotations", "--data-dir", str(tmp_path / "d"), "--out", str(out),
                     "--hash-dim", str(DIM))
    assert result.exit_code == 0, result.output
    assert "1 viewpoints have no annotation file" in result.output
    assert "100.0% of the 4 navigable candidates" in result.output
    store = open_features(out)
    assert sorted(store.keys()) == ["s_a", "s_b", "s_c"] and store.dim == 3 * DIM + 2
    with h5py.File(out) as f:
        assert f.attrs["kind"] == KIND and "not comparable with image features" in f.attrs["warning"]
        assert f.attrs["viewpoints_without_annotations"] == 1
    again = run_cli("features", "--from-annotations", "--data-dir", str(tmp_path / "d"), "--out", str(out))
    assert again.exit_code != 0 and "--overwrite" in again.output


def test_data_dir_without_reverie_bbox_names_the_folder_and_the_download(tmp_path):
    data = tiny(tmp_path, with_boxes=False)
    with pytest.raises(DataError, match=r"reverie_bbox.*REVERIE"):
        annotations_dir(data)
    result = run_cli("features", "--from-annotations", "--data-dir", str(tmp_path), "--out",
                     str(tmp_path / "x.h5"))
    assert result.exit_code != 0 and "reverie_bbox" in result.output


def test_real_scans_cover_nine_in_ten_candidates(shared_data, tmp_path):
    """The issue's target (>= 90 % of navigable candidates non-zero) on the real annotations, on the first
    train and the first val_unseen scan to stay quick (all 90 scans: 95.0 %, docs/data.md)."""
    data = DataDir.open(shared_data)
    det = AnnotationsDetector(annotations_dir(data))
    run = AnnotationFeatureRun()
    canon = load_canonical()
    rooms = load_room_map(canon=canon)
    scans = json.loads((shared_data / "r2r" / "split_scans.json").read_text())
    for scan in (scans["train"][0], scans["val_unseen"][0]):
        scan_features(data.graphs()[scan], det, HashedLabels(), run, canon, rooms)
    assert not run.missing
    assert run.candidate_coverage >= 0.90
