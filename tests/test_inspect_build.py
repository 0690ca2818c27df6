"""`syfis inspect` on datasets made by the real `syfis build` (sample world), and corrupted copies."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from conftest import run_cli

from syfis.inspect.dataset import BuiltDataset
from syfis.inspect.stats import summarize
from syfis.inspect.validate import SUPPORTED_SCHEMA_VERSIONS, validate_dataset

SHARD0, SHARD1 = "val_seen-00000-of-00002.parquet", "val_seen-00001-of-00002.parquet"


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("inspect-build") / "syfis-out"
    result = run_cli("build", "--split", "val_seen", "--num-shards", "2", "--out", out)
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture
def copy(built, tmp_path) -> Path:
    return Path(shutil.copytree(built, tmp_path / "syfis-out"))


def _problems(root: Path) -> list[str]:
    return [str(p) for p in validate_dataset(BuiltDataset(root)).problems]


def test_the_build_writes_a_schema_version_inspect_reads():
    from syfis.builder.columns import SCHEMA_VERSION

    assert SCHEMA_VERSION in SUPPORTED_SCHEMA_VERSIONS


def test_a_fresh_build_validates(built):
    assert _problems(built) == []
    result = run_cli("inspect", built, "--validate")
    assert result.exit_code == 0, result.output
    assert "valid: 2 shards" in result.output


def test_summary_agrees_with_the_builds_own_counts(built):
    entry = json.loads((built / "meta" / "info.json").read_text())["splits"]["val_seen"]
    s = summarize(BuiltDataset(built).read())
    assert s["rows"] == entry["rows"] > 0
    assert s["trajectories"] == entry["trajectories_with_rows"]
    assert {k: v for k, v in s["categories"].items() if v} == {
        k: v for k, v in entry["categories"].items() if v
    }
    assert s["fallback"]["rows"] == entry["fallback_rows"]
    assert s["negatives"]["per_row_histogram"] == {
        k: v for k, v in entry["rows_by_num_negatives"].items() if v
    }
    assert s["negatives"]["per_row_mean"] == pytest.approx(entry["negatives_per_row"], abs=1e-4)
    assert s["negatives"]["by_kind"]["hard"]["total"] == entry["hard_negatives"]
    assert s["negatives"]["by_kind"]["easy"]["total"] == entry["easy_negatives"]


def test_truncated_shard_of_a_real_build(copy):
    shard = copy / "data" / SHARD1
    shard.write_bytes(shard.read_bytes()[:1000])
    problems = _problems(copy)
    assert any(p.startswith(str(shard)) and "sha256 differs" in p for p in problems)
    assert any(p.startswith(str(shard)) and "unreadable Parquet" in p for p in problems)
    assert any("[split val_seen]: meta/info.json counts" in p for p in problems)


def test_missing_shard_of_a_real_build(copy):
    (copy / "data" / SHARD0).unlink()
    problems = _problems(copy)
    assert sum(p.startswith(str(copy / "data" / SHARD0)) and "missing shard" in p for p in problems) == 2
    result = run_cli("inspect", copy, "--validate")
    assert result.exit_code == 1 and "missing shard" in result.output


def test_tampered_count_of_a_real_build(copy):
    info_path = copy / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    info["splits"]["val_seen"]["rows"] += 1
    info_path.write_text(json.dumps(info))
    rows = info["splits"]["val_seen"]["rows"]
    assert _problems(copy) == [
        f"{info_path} [split val_seen]: meta/info.json counts {rows} rows, the readable "
        f"shards hold {rows - 1} (rerun `syfis build` with the same --out; complete shards "
        "are kept, damaged ones rebuilt)"
    ]


def test_tampered_category_count_of_a_real_build(copy):
    info_path = copy / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    entry = info["splits"]["val_seen"]
    entry["categories"]["STOP"] += 1
    entry["hard_negatives"] += 2
    info_path.write_text(json.dumps(info))
    problems = _problems(copy)
    assert any("category counts" in p and "differ from the rows'" in p for p in problems)
    assert any(f"hard_negatives = {entry['hard_negatives']}, the rows give {entry['hard_negatives'] - 2}" in p
               for p in problems)


def test_tampered_row_of_a_real_build(copy):
    shard = copy / "data" / SHARD0
    table = pq.read_table(shard)
    rows = table.to_pylist()
    r = next(i for i, row in enumerate(rows) if row["negatives"])
    rows[r]["negatives"][0]["text"] = rows[r]["positive"]
    rows[r + 1]["agent_view"] = 36
    pq.write_table(pa.Table.from_pylist(rows, schema=table.schema), shard, compression="zstd")
    problems = _problems(copy)
    where = f"{shard} [row {r} (traj_id {rows[r]['traj_id']}, step {rows[r]['step']})]"
    assert f"{where}: a negative equals the positive" in problems
    after = f"{shard} [row {r + 1} (traj_id {rows[r + 1]['traj_id']}, step {rows[r + 1]['step']})]"
    assert f"{after}: agent_view is not a view index 0–35" in problems
    assert any(p.startswith(str(shard)) and "sha256 differs" in p for p in problems)


def test_interrupted_build_leftovers(copy):
    (copy / "data" / f".{SHARD1}.tmp").write_bytes(b"PAR1 partial")
    info_path = copy / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    info["splits"]["val_seen"]["complete"] = False
    info["splits"]["val_seen"]["shards"] = info["splits"]["val_seen"]["shards"][:1]
    info_path.write_text(json.dumps(info))
    problems = _problems(copy)
    assert any(
        f".{SHARD1}.tmp: temporary file left by an interrupted or running build" in p for p in problems
    )
    assert any("incomplete build: 1 of 2 shards recorded" in p for p in problems)
    assert any(f"{SHARD1}: shard is not listed in meta/info.json" in p for p in problems)


def test_samples_where_on_a_real_build(built, tmp_path):
    out = tmp_path / "s.json"
    result = run_cli(
        "inspect", built, "--samples", "3", "--where", "category=LEFT,fallback=false", "--json", out
    )
    assert result.exit_code == 0, result.output
    picked = json.loads(out.read_text())["samples"]["steps"]
    table = BuiltDataset(built).read()
    rows = {(r["traj_id"], r["step"]): r for r in table.to_pylist()}
    assert len(picked) == 3
    for p in picked:
        row = rows[(p["traj_id"], p["step"])]
        assert row["category"] == "LEFT" and not row["fallback"]
        if row.get("tier", "target") == "target":  # the paper's rule, or the default rule's target tier
            assert row["landmark"] in row["distinctive"]
