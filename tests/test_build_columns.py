"""The columnar row construction: dictionary arrays, rendered pairs, per-key lists, and shard files
that read back as the plain schema (the writer gets dictionary arrays; readers must not notice)."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from conftest import run_cli
from test_build_pipeline import write_world

from syfis.builder.columns import SCHEMA, KeyedList, Template, dictionary_array, gather_lists, render_pairs


def test_dictionary_array_keeps_only_used_entries_and_nulls():
    arr = dictionary_array(np.array([3, -1, 1, 3]), pa.array(["a", "b", "c", "d"]))
    assert arr.to_pylist() == ["d", None, "b", "d"]
    assert arr.dictionary.to_pylist() == ["b", "d"]  # order kept, unused dropped
    masked = dictionary_array(np.array([0, 2]), pa.array(["x", "y", "z"]), null=np.array([False, True]))
    assert masked.to_pylist() == ["x", None] and masked.dictionary.to_pylist() == ["x"]
    assert dictionary_array(np.array([], dtype=np.int64), pa.array(["x"])).to_pylist() == []


def test_render_pairs_matches_the_template_and_its_nulls():
    phrases, labels = pa.array(["go past", "turn left"]), pa.array(["sofa", "door"])
    verb, label = np.array([0, 1, -1, 0]), np.array([1, 0, 0, 1])
    out = render_pairs(Template.parse("{verb} the {landmark}"), verb, label, phrases, labels)
    assert out.to_pylist() == ["go past the door", "turn left the sofa", None, "go past the door"]
    assert len(out.dictionary) == 2  # each distinct pair rendered once
    # A template without {verb} does not depend on the verb: no null for a missing one.
    bare = render_pairs(Template.parse("to the {landmark}!"), verb, label, phrases, labels)
    assert bare.to_pylist() == ["to the door!", "to the sofa!", "to the sofa!", "to the door!"]
    no_label = render_pairs(Template.parse("{landmark}"), verb, np.array([-1, 0, 0, 0]), phrases, labels)
    assert no_label.to_pylist() == [None, "sofa", "sofa", "sofa"]


def test_keyed_list_gathers_rows_without_materialising_strings():
    keyed = KeyedList(pa.array([["a", "b"], None, [], ["b"]], pa.list_(pa.string())))
    got = keyed.take(np.array([3, 0, 0, 2, 1]))
    assert got.to_pylist() == [["b"], ["a", "b"], ["a", "b"], [], None]
    assert pa.types.is_dictionary(got.type.value_type)
    scores = KeyedList(pa.array([[0.5, 0.25], [1.0]], pa.list_(pa.float32())))
    assert scores.take(np.array([1, 0])).to_pylist() == [[1.0], [0.5, 0.25]]
    offsets, flat = gather_lists(np.array([0, 2, 2]), np.array([2, 0, 1]), np.array([2, 0, 2]))
    assert offsets.tolist() == [0, 1, 3, 4] and flat.tolist() == [2, 0, 1, 2]


@pytest.fixture(scope="module")
def hand_out(tmp_path_factory):
    root = write_world(tmp_path_factory.mktemp("colworld"))
    out = root / "out"
    table = root / "table.parquet"
    result = run_cli("build", "--split", "train", "--data-dir", root, "--landmark-table", table, "--out", out,
                     "--landmark-rule", "paper")
    assert result.exit_code == 0, result.output
    return out


def test_shards_read_back_as_the_plain_schema_with_their_fingerprint(hand_out):
    path = hand_out / "data" / "train-00000-of-00001.parquet"
    shard = pq.ParquetFile(path)
    assert shard.schema_arrow.equals(SCHEMA)  # strings, not dictionary<…>, for every reader
    info = json.loads((hand_out / "meta" / "info.json").read_text())["splits"]["train"]
    meta = shard.metadata.metadata
    assert meta[b"syfis.fingerprint"].decode() == info["fingerprint"]
    assert meta[b"syfis.schema_version"] == b"syfis.dataset/1"
    # Every string column is dictionary-encoded, and a dictionary holds only what the rows use.
    column = shard.metadata.row_group(0).column(shard.schema_arrow.names.index("viewpoint"))
    assert "RLE_DICTIONARY" in column.encodings
    stored = pq.ParquetFile(path, read_dictionary=["viewpoint"]).read(columns=["viewpoint"])
    # The dictionary page holds the 3 viewpoints the rows use, not the graph's 6.
    assert sorted(stored.column(0).chunk(0).dictionary.to_pylist()) == ["A" * 32, "B" * 32, "F" * 32]


def test_stage_reports_carry_cpu_seconds(hand_out):
    info = json.loads((hand_out / "meta" / "info.json").read_text())["splits"]["train"]
    for stage in info["pipeline"]:
        assert stage["cpu_seconds"] >= 0.0
    record = json.loads((hand_out / "meta" / "shards" / "train-00000-of-00001.json").read_text())
    assert record["cpu_seconds"] >= 0.0


def test_integer_ids_are_kept_as_numbers_only_when_plain(tmp_path):
    from syfis.builder.augment import write_r2r
    from syfis.builder.ids import numeric_ids
    from syfis.builder.trajectories import read_chunks

    def read(path, fast=True):
        (chunk,) = read_chunks(path, fast=fast)
        return chunk

    base = {"scan": "s", "path": ["a", "b"], "heading": 0.0, "instructions": []}
    write_r2r([{**base, "path_id": i} for i in (5, 0, 12)], tmp_path / "ints.json")
    for fast in (True, False):
        ints = read(tmp_path / "ints.json", fast)
        assert ints.int_ids.tolist() == [5, 0, 12] and ints.ids() == ["5", "0", "12"]
        assert ints.numbers().tolist() == numeric_ids(ints.ids()).tolist()
        assert ints.subset(np.array([2, 0])).int_ids.tolist() == [12, 5]
    write_r2r([{**base, "path_id": i} for i in (5, -1, 10**18)], tmp_path / "negative.json")
    negative = read(tmp_path / "negative.json")
    assert negative.int_ids.tolist() == [5, -1, -1] and negative.numbers() is None  # "-1" is not plain
    write_r2r([{**base, "path_id": i} for i in ("7", "007")], tmp_path / "text.json")
    text = read(tmp_path / "text.json")
    assert text.int_ids.tolist() == [7, -1] and text.numbers() is None
