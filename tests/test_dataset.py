"""syfis.dataset: the one definition of a SyFiS folder (names, info.json, counts, recorded paths)."""

from __future__ import annotations

import io
import json
import tokenize
from pathlib import Path

import pytest

from syfis import dataset as ds
from syfis.errors import DataError

REPO = Path(__file__).resolve().parents[1]


def test_shard_names_round_trip_and_reject_temporaries():
    assert ds.shard_name("val_seen", 3, 12) == "val_seen-00003-of-00012.parquet"
    assert ds.parse_shard_name("val_seen-00003-of-00012.parquet") == ds.ShardName("val_seen", 3, 12)
    # a split name may itself contain dashes
    assert ds.parse_shard_name("my-aug-00000-of-00001.parquet") == ds.ShardName("my-aug", 0, 1)
    assert ds.ShardName("train", 0, 1).record_file == "train-00000-of-00001.json"
    others = (".train-00000-of-00001.parquet.4711.tmp", "train-0-of-1.parquet", "train-00000-of-00001.json")
    for other in others:
        assert ds.parse_shard_name(other) is None


def test_shard_counts_add_and_refuse_the_old_prefixed_keys():
    a = ds.ShardCounts(steps=10, rows=7, fallback=2, dropped_steps={"no_target_labels": 3},
                       categories={"LEFT": 4, "STOP": 3}, rows_by_num_negatives={"3": 5, "10": 2})
    b = ds.ShardCounts(steps=5, rows=5, categories={"LEFT": 1, "UP": 4})
    a.add(b)
    assert (a.steps, a.rows, a.fallback) == (15, 12, 2)
    assert a.categories == {"LEFT": 5, "STOP": 3, "UP": 4}
    assert list(a.to_dict()["rows_by_num_negatives"]) == ["3", "10"]  # numeric order, not "10" < "3"
    assert ds.ShardCounts.from_dict(json.loads(json.dumps(a.to_dict()))) == a
    # the counts of a record written before the typed format: not misread (the shard is rebuilt)
    old = {"steps": 10, "rows": 7, "drop:no_target_labels": 3, "category:LEFT": 4, "negatives:3": 5}
    assert ds.ShardCounts.from_dict(old) is None


def test_split_entry_derives_its_rates_from_the_counts():
    counts = ds.ShardCounts(steps=20, rows=10, fallback=4, rows_by_num_negatives={"0": 2, "3": 8})
    entry = ds.SplitEntry.from_counts("train", counts, complete=True, num_shards=1)
    assert entry.fallback_rate == 0.4
    assert entry.distinctive_share_of_steps == (10 - 4) / 20
    assert entry.negatives_per_row == 24 / 10
    assert entry.row_counts == {"fallback_rows": 4, "anchor_missing": 0, "hard_negatives": 0,
                                "easy_negatives": 0}


def test_info_written_then_read_back(tmp_path):
    info = ds.DatasetInfo(packages={"python": "3.11"})
    info.splits["train"] = ds.SplitEntry(
        "train", complete=True, num_shards=1, rows=5,
        shards=[ds.ShardRecord("train-00000-of-00001.parquet", "train", 5, "ab" * 32, 1234)],
        inputs={"trajectories": {"file": "paths.json", "sha256": "cd" * 32, "records": 2}},
    )
    ds.write_info(tmp_path, info)
    raw = json.loads((tmp_path / "meta" / "info.json").read_text())
    assert raw["rows"] == {"train": 5} and raw["format"] == "syfis.info/2"
    assert raw["splits"]["train"]["shards"] == [
        {"file": "train-00000-of-00001.parquet", "rows": 5, "bytes": 1234, "sha256": "ab" * 32}
    ]
    back = ds.load_info(tmp_path)
    assert back.splits["train"].shards == info.splits["train"].shards
    assert back.splits["train"].input_path("trajectories", tmp_path) == tmp_path / "paths.json"
    assert not list((tmp_path / "meta").glob("*.tmp"))


def test_info_of_the_previous_generation_still_reads(tmp_path):
    """info.json as syfis wrote it before syfis.dataset (format syfis.info/1, paths as given)."""
    (tmp_path / "meta").mkdir()
    old = {"format": "syfis.info/1", "schema_version": "syfis.dataset/1", "columns": {"step": "int16"},
           "packages": {}, "rows": {"aug": 3},
           "splits": {"aug": {"complete": True, "num_shards": 1, "rows": 3, "fallback_rows": 1,
                              "dropped_steps": {"no_target_labels": 2}, "categories": {"LEFT": 3},
                              "config": {"data_dir": "/data/r2r", "trajectories": "aug_paths.json"},
                              "inputs": {"trajectories": {"file": "aug_paths.json"}, "data_dir": "/data/r2r"},
                              "shards": [{"file": "aug-00000-of-00001.parquet", "rows": 3}]}}}
    (tmp_path / "meta" / "info.json").write_text(json.dumps(old))
    info = ds.load_info(tmp_path)
    entry = info.splits["aug"]
    assert (entry.rows, entry.fallback_rows, entry.dropped_steps) == (3, 1, {"no_target_labels": 2})
    assert entry.input_path("data_dir", tmp_path) == Path("/data/r2r")
    assert info.drop_reasons == {"aug": {"no_target_labels": 2}}


def test_another_schema_version_is_a_clear_error(tmp_path):
    (tmp_path / "meta").mkdir()
    (tmp_path / "meta" / "info.json").write_text(json.dumps({"schema_version": "syfis.dataset/9"}))
    with pytest.raises(DataError, match=r"schema version 'syfis.dataset/9' is not one this syfis reads"):
        ds.load_info(tmp_path)
    # lenient read for `inspect --validate`, which reports it as a problem of its own
    assert ds.load_info(tmp_path, check=False).schema_version == "syfis.dataset/9"


def test_recorded_paths_are_portable(tmp_path, monkeypatch):
    home = tmp_path / "home" / "alice"
    out = tmp_path / "work" / "syfis-out"
    (out / "landmarks").mkdir(parents=True)
    home.mkdir(parents=True)
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(tmp_path / "work")
    assert ds.portable_path("syfis-out/landmarks/clip.parquet", out) == "landmarks/clip.parquet"
    assert ds.portable_path(out, out) == "."
    assert ds.portable_path(home / "data" / "r2r", out) == "~/data/r2r"  # no user name in the dataset
    assert ds.portable_path("aug.json", out) == (tmp_path / "work" / "aug.json").as_posix()
    assert ds.recorded_path("~/data/r2r", out) == home / "data" / "r2r"
    assert ds.recorded_path("landmarks/clip.parquet", out) == out / "landmarks" / "clip.parquet"
    assert ds.recorded_path(None, out) is None


def _code_strings(path: Path) -> list[tuple[int, str]]:
    """String literals of a module that are not docstrings (a docstring starts with triple quotes)."""
    out = []
    for tok in tokenize.generate_tokens(io.StringIO(path.read_text(encoding="utf-8")).readline):
        if tok.type == tokenize.STRING and not tok.string.lstrip("rbfuRBFU").startswith(('"""', "'''")):
            out.append((tok.start[0], tok.string))
    return out


def test_no_other_module_parses_shard_names_or_info_json():
    """syfis/dataset.py owns the layout: nobody else spells info.json's path or a shard-name pattern."""
    offenders = []
    files = [*(REPO / "syfis").rglob("*.py"), *(REPO / "cli").rglob("*.py")]
    assert len(files) > 50
    for path in files:
        if path == REPO / "syfis" / "dataset.py":
            continue
        for line, text in _code_strings(path):
            body = text.strip("rbfuRBFU\"'")
            if body in ("info.json", "meta/info.json", "shards", "meta/shards") or (
                "-of-" in body and any(tag in body for tag in ("05d", r"\d{5}", "[0-9]"))
            ):
                offenders.append(f"{path.relative_to(REPO)}:{line}: {text}")
    assert offenders == []


def test_the_default_template_has_one_home():
    """The builder fills DEFAULT_TEMPLATE and inspect checks rows against it: both import syfis.dataset's.

    The one copy allowed is `syfis build --help`'s text (the CLI does not import pyarrow to draw its help),
    and that one is checked against the constant here.
    """
    from typer.main import get_command

    from syfis.builder.config import BuildConfig
    from syfis.cli.app import app
    from syfis.inspect import rows, validate

    spelled = []
    for path in [*(REPO / "syfis").rglob("*.py"), *(REPO / "cli").rglob("*.py")]:
        if path != REPO / "syfis" / "dataset.py":
            spelled += [f"{path.relative_to(REPO)}:{line}" for line, text in _code_strings(path)
                        if text.strip("rbfuRBFU\"'") == ds.DEFAULT_TEMPLATE]
    assert spelled == []
    assert BuildConfig().template == ds.DEFAULT_TEMPLATE
    assert rows.check_rows.__defaults__[0] == ds.DEFAULT_TEMPLATE
    assert validate._config_expectations(None) == (ds.DEFAULT_TEMPLATE, None)
    build = get_command(app).commands["build"]
    (template_help,) = [p.help for p in build.params if p.name == "template"]
    assert f'"{ds.DEFAULT_TEMPLATE}"' in template_help
