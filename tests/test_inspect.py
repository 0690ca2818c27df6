"""`syfis inspect`: summary numbers, validation of corrupted copies, the --where language, samples."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from conftest import run_cli
from test_inspect_fixtures import rows_schema, sha256, write_fake_dataset, write_fake_r2r

from syfis.errors import SyfisError
from syfis.inspect.dataset import BuiltDataset
from syfis.inspect.rows import verb_of_sentence
from syfis.inspect.samples import sample_rows
from syfis.inspect.stats import summarize
from syfis.inspect.validate import validate_dataset
from syfis.inspect.where import apply_where, parse_where


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> Path:
    return write_fake_dataset(tmp_path_factory.mktemp("inspect") / "ds")


@pytest.fixture
def copy(clean, tmp_path) -> Path:
    return Path(shutil.copytree(clean, tmp_path / "ds"))


def _table(root: Path):
    return BuiltDataset(root).read()


# --- summary -----------------------------------------------------------------------------------


def test_summary_numbers_follow_the_fixture_rules(clean):
    # 15 trajectories (10 train, 5 val_seen) of 3 moves + STOP. Move k of trajectory t is
    # MOVES[(t + k) % 5]: over t = 0..9 each residue appears 6 times, over t = 0..4 3 times.
    # One step in four (t + k ≡ 0 mod 4, exactly one k per t) is a fallback with 2 easy negatives;
    # the others have 1 hard + 2 easy.
    s = summarize(_table(clean))
    assert s["rows"] == 60 and s["trajectories"] == 15 and s["scans"] == 1
    assert s["splits"] == {
        "train": {"rows": 40, "trajectories": 10},
        "val_seen": {"rows": 20, "trajectories": 5},
    }
    assert s["categories"] == {"FORWARD": 9, "LEFT": 9, "RIGHT": 9, "UP": 9, "DOWN": 9, "STOP": 15}
    assert s["fallback"] == {"rows": 15, "rate": 0.25}
    assert s["negatives"]["per_row_mean"] == pytest.approx(2.75)
    assert s["negatives"]["per_row_histogram"] == {"2": 15, "3": 45}
    assert s["negatives"]["by_kind"]["hard"] == {"total": 45, "per_row": 0.75}
    assert s["negatives"]["by_kind"]["easy"] == {"total": 120, "per_row": 2.0}
    assert s["top_landmarks"] == [["oven", 45], ["wall", 15]]
    assert s["top_verbs"][0] == ["stop at", 15]
    assert s["top_distinctive"] == [["oven", 45], ["sink", 45]]
    assert s["landmark_sets"]["distinctive"]["mean"] == pytest.approx(1.5)
    assert s["landmark_sets"]["distinctive"]["empty_rows"] == 15


def test_cli_summary_and_json(clean, tmp_path):
    out = tmp_path / "numbers.json"
    result = run_cli("inspect", clean, "--split", "val_seen", "--json", out)
    assert result.exit_code == 0, result.output
    assert "val_seen" in result.output and "fallback rate" in result.output
    numbers = json.loads(out.read_text())
    assert numbers["summary"]["rows"] == 20 and numbers["summary"]["trajectories"] == 5
    assert numbers["summary"]["categories"]["STOP"] == 5
    assert numbers["summary"]["drop_reasons"] == {"val_seen": {"target_view_has_no_landmarks": 2}}


def test_unknown_split_is_a_clear_error(clean):
    result = run_cli("inspect", clean, "--split", "test")
    assert result.exit_code == 1
    assert "no shards for split 'test'" in result.output and "train, val_seen" in result.output


# --- validation --------------------------------------------------------------------------------


def _problems(root: Path) -> list[str]:
    return [str(p) for p in validate_dataset(BuiltDataset(root)).problems]


def test_clean_dataset_validates(clean):
    assert _problems(clean) == []
    result = run_cli("inspect", clean, "--validate")
    assert result.exit_code == 0, result.output
    assert "valid: 3 shards, 60 rows" in result.output


def test_truncated_shard(copy):
    shard = copy / "data" / "train-00001-of-00002.parquet"
    shard.write_bytes(shard.read_bytes()[: shard.stat().st_size // 2])
    problems = _problems(copy)
    assert any("train-00001-of-00002.parquet: sha256 differs" in p for p in problems)
    assert any("train-00001-of-00002.parquet: unreadable Parquet" in p for p in problems)
    assert any("[split train]" in p and "counts 40 rows, the readable shards hold 20" in p for p in problems)
    result = run_cli("inspect", copy, "--validate")
    assert result.exit_code == 1 and "invalid:" in result.output


def test_missing_shard(copy):
    (copy / "data" / "train-00000-of-00002.parquet").unlink()
    problems = _problems(copy)
    assert any(
        p.startswith(str(copy / "data" / "train-00000-of-00002.parquet")) and "missing shard" in p
        for p in problems
    )
    assert any("counts 40 rows, the readable shards hold 20" in p for p in problems)


def test_tampered_count(copy):
    info_path = copy / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    info["splits"]["val_seen"]["rows"] = 21
    info["splits"]["train"]["shards"][0]["rows"] += 1
    info_path.write_text(json.dumps(info))
    problems = _problems(copy)
    assert len(problems) == 2, problems
    assert "[split val_seen]: meta/info.json counts 21 rows, the readable shards hold 20" in problems[-1]
    first = info["splits"]["train"]["shards"][0]
    assert (
        f"{Path(first['file']).name}: holds {first['rows'] - 1} rows, meta/info.json says {first['rows']}"
        in problems[0]
    )


def _rewrite_row(root: Path, shard_name: str, row: int, changes: dict, update_sha: bool) -> None:
    shard = root / "data" / shard_name
    rows = pq.read_table(shard).to_pylist()
    rows[row].update(changes)
    pq.write_table(pa.Table.from_pylist(rows, schema=rows_schema()), shard, compression="zstd")
    if update_sha:
        info_path = root / "meta" / "info.json"
        info = json.loads(info_path.read_text())
        for entry in info["splits"]["val_seen"]["shards"]:
            entry["sha256"] = sha256(shard)
        info_path.write_text(json.dumps(info))


def test_tampered_rows_are_named_by_file_and_row(copy):
    name = "val_seen-00000-of-00001.parquet"
    rows = pq.read_table(copy / "data" / name).to_pylist()
    negatives = [dict(rows[5]["negatives"][0], text=rows[5]["positive"])] + rows[5]["negatives"][1:]
    _rewrite_row(copy, name, 3, {"target_view": 40}, update_sha=True)
    _rewrite_row(copy, name, 5, {"negatives": negatives}, update_sha=True)
    _rewrite_row(copy, name, 6, {"anchor": rows[6]["positive"]}, update_sha=True)
    _rewrite_row(copy, name, 9, {"next_viewpoint": None}, update_sha=True)
    problems = _problems(copy)
    where = f"{copy / 'data' / name} [row"
    t3, t5, t6, t9 = (f"traj_id {rows[i]['traj_id']}, step {rows[i]['step']}" for i in (3, 5, 6, 9))
    assert f"{where} 3 ({t3})]: target_view is not a view index 0–35" in problems
    assert f"{where} 5 ({t5})]: a negative equals the positive" in problems
    assert f"{where} 6 ({t6})]: anchor equals the positive (it needs a different verb)" in problems
    assert f"{where} 9 ({t9})]: next_viewpoint is null on a move that is not STOP" in problems
    # The checksum was updated, so only the values give the tampering away.
    assert not any("sha256" in p for p in problems)


def test_tampered_row_without_new_checksum_fails_the_checksum(copy):
    _rewrite_row(copy, "val_seen-00000-of-00001.parquet", 0, {"landmark": "oven"}, update_sha=False)
    assert any("val_seen-00000-of-00001.parquet: sha256 differs" in p for p in _problems(copy))


def test_anchor_with_the_positives_verb(copy):
    name = "val_seen-00000-of-00001.parquet"
    row = pq.read_table(copy / "data" / name).to_pylist()[1]
    # Same verb, other landmark: the anchor must share the landmark and change the verb.
    _rewrite_row(copy, name, 1, {"anchor": f"{row['verb']} sink"}, update_sha=True)
    assert any("row 1 " in p and "anchor does not use the positive's landmark" in p for p in _problems(copy))
    assert (
        verb_of_sentence("{verb} {landmark}", "walk down the stairs wall", "wall") == "walk down the stairs"
    )
    assert (
        verb_of_sentence("{verb} to the {landmark}", "turn left to the dining table", "dining table")
        == "turn left"
    )
    assert verb_of_sentence("{verb} {landmark}", "turn left oven", "sink") is None


def test_stray_temporary_file_and_unlisted_shard(copy):
    (copy / "data" / "train-00000-of-00002.parquet.tmp").write_bytes(b"partial")
    shutil.copy(
        copy / "data" / "val_seen-00000-of-00001.parquet", copy / "data" / "test-00000-of-00001.parquet"
    )
    problems = _problems(copy)
    assert any(
        "train-00000-of-00002.parquet.tmp: temporary file left by an interrupted" in p for p in problems
    )
    assert any("test-00000-of-00001.parquet: shard is not listed in meta/info.json" in p for p in problems)


def test_wrong_column_type_and_schema_version(copy):
    shard = copy / "data" / "val_seen-00000-of-00001.parquet"
    table = pq.read_table(shard)
    table = table.set_column(
        table.schema.get_field_index("agent_view"),
        "agent_view",
        pa.array([str(v) for v in table.column("agent_view").to_pylist()]),
    )
    pq.write_table(table, shard)
    info_path = copy / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    info["schema_version"] = "syfis.dataset/99"
    info_path.write_text(json.dumps(info))
    problems = _problems(copy)
    assert any("column 'agent_view' has type string, expected integer view index" in p for p in problems)
    assert any("schema version 'syfis.dataset/99' is not one this syfis reads" in p for p in problems)


def test_missing_info_json(copy):
    (copy / "meta" / "info.json").unlink()
    problems = _problems(copy)
    assert any("meta/info.json is missing" in p for p in problems)
    assert run_cli("inspect", copy, "--validate").exit_code == 1


# --- --where and samples -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "expr, rows",
    [
        ("category=UP", 9),
        ("category=up", 9),
        ("category=LEFT|RIGHT", 18),
        ("landmark=oven", 45),
        ("fallback=true", 15),
        ("fallback=true,category=STOP", 4),
        ("category=STOP AND split=train", 10),
        ("step>=2", 30),
        ("step!=0", 45),
        ("distinctive=sink", 45),
        ("distinctive!=sink", 15),
        ("negative_kind=hard", 45),
        ("negative=bed", 60),
        ("positive~OVEN", 45),
        ("scan=scanA", 60),
        ("next_viewpoint=null", 15),
    ],
)
def test_where_filters(clean, expr, rows):
    assert apply_where(_table(clean), expr).num_rows == rows


def test_where_fallback_stop_count_by_hand(clean):
    # STOP is step 3; fallback needs (t + 3) % 4 == 0, i.e. t ∈ {1, 5, 9} (train) and {1} (val_seen).
    kept = apply_where(_table(clean), "fallback=true,category=STOP")
    assert sorted(zip(kept.column("split").to_pylist(), kept.column("traj_id").to_pylist(), strict=True)) == [
        ("train", "101"),
        ("train", "105"),
        ("train", "109"),
        ("val_seen", "101"),
    ]


@pytest.mark.parametrize(
    "expr, message",
    [
        ("colour=red", "no column 'colour'"),
        ("fallback=maybe", "true or false"),
        ("step>=two", "whole number"),
        ("category", "cannot read 'category'"),
        ("", "empty filter"),
    ],
)
def test_where_errors(clean, expr, message):
    with pytest.raises(SyfisError, match=message):
        apply_where(_table(clean), expr) if expr else parse_where(expr)


@pytest.mark.parametrize(
    "expr, message",
    [  # issue 28 item 5: a value no row can have is a typo, said with the values there are
        ("category=UPP", "--where category=UPP: no row can have category 'UPP' (category values: FORWARD, "
                         "LEFT, RIGHT, UP, DOWN, STOP)"),
        ("category!=LEFT|RIHGT", "no row can have category 'RIHGT'"),
        ("split=valseen", "--where split=valseen: no row can have split 'valseen' (split values in this "
                          "dataset: train, val_seen)"),
        ("verb=jump", "no row can have verb 'jump' (verb values in this dataset: go down, go forward, go up, "
                      "stop at, turn left, turn right)"),
        ("negative_kind=medium", "no row can have negative_kind 'medium' (negative_kind values: hard, easy)"),
    ],
)
def test_where_on_a_value_no_row_can_have_lists_the_known_values(clean, expr, message):
    with pytest.raises(SyfisError) as e:
        apply_where(_table(clean), expr)
    assert message in str(e.value)


def test_where_on_a_known_value_without_rows_still_selects_none(clean):
    # UP is a category even where no row has it: 0 rows, not an error
    import pyarrow.compute as pc

    table = _table(clean)
    no_up = table.filter(pc.not_equal(table.column("category"), "UP"))
    assert apply_where(no_up, "category=UP").num_rows == 0 < apply_where(table, "category=UP").num_rows


def test_cli_where_category_typo_is_one_line(clean):
    result = run_cli("inspect", clean, "--samples", "2", "--where", "category=UPP")
    assert result.exit_code == 1, result.output
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: --where category=UPP: no row can have"), result.stderr


def test_samples_are_deterministic_and_independent_of_sharding(clean, tmp_path):
    resharded = write_fake_dataset(tmp_path / "other", layout={"train": (10, 3), "val_seen": (5, 2)})
    keys = [
        [(r["split"], r["traj_id"], r["step"]) for r in sample_rows(_table(root), 8, seed=3)]
        for root in (clean, resharded)
    ]
    assert keys[0] == keys[1] and len(set(keys[0])) == 8
    other_seed = [(r["split"], r["traj_id"], r["step"]) for r in sample_rows(_table(clean), 8, seed=4)]
    assert other_seed != keys[0]


def test_viewpoint_is_forced_into_the_sample(tmp_path):
    root = write_fake_dataset(tmp_path / "ds", viewpoint_zero="special")
    rows = sample_rows(_table(root), 3, seed=0, viewpoint="special")
    assert rows[0]["viewpoint"] == "special" and len(rows) == 3


def test_cli_samples_with_where(clean):
    result = run_cli("inspect", clean, "--samples", "4", "--where", "category=UP,fallback=false")
    assert result.exit_code == 0, result.output
    assert "4 sampled step(s)" in result.output
    table = result.output.split("4 sampled step(s)")[1]  # after the summary
    assert "go up oven" in table or "walk up oven" in table
    assert "turn left" not in table and "(fallback)" not in table
    assert "kitchen" in table or "stairs" in table  # the instruction context


def test_cli_bad_where_is_one_red_line(clean):
    result = run_cli("inspect", clean, "--samples", "2", "--where", "colour=red")
    assert result.exit_code == 1 and "no column 'colour'" in result.output
    assert "Traceback" not in result.output


# --- --mentions --------------------------------------------------------------------------------


def test_mentions_from_the_instructions_column(clean, tmp_path):
    # Even trajectories mention the kitchen: train t = 0,2,4,6,8 and val_seen t = 0,2,4 → 8
    # trajectories, 32 steps; one step of each is a fallback ("wall"), the rest name the oven.
    out = tmp_path / "m.json"
    result = run_cli("inspect", clean, "--mentions", "kitchen", "--json", out)
    assert result.exit_code == 0, result.output
    m = json.loads(out.read_text())["mentions"]
    assert (m["steps"], m["trajectories"]) == (32, 8)
    assert [(e["landmark"], e["steps"]) for e in m["landmarks"]] == [("oven", 24), ("wall", 8)]
    assert m["landmark_is_word"] == 0


def test_mentions_from_the_r2r_file_when_rows_lack_instructions(copy, tmp_path):
    for shard in (copy / "data").glob("*.parquet"):
        pq.write_table(pq.read_table(shard).drop_columns(["instructions"]), shard)
    data = tmp_path / "data"
    write_fake_r2r(data, "train", 10)
    write_fake_r2r(data, "val_seen", 5)
    out = tmp_path / "m.json"
    assert (
        run_cli("inspect", copy, "--mentions", "kitchens", "--json", out).exit_code == 1
    )  # needs --data-dir
    result = run_cli("inspect", copy, "--mentions", "kitchen", "--data-dir", data, "--json", out)
    assert result.exit_code == 0, result.output
    assert json.loads(out.read_text())["mentions"]["steps"] == 32
