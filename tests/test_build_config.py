"""The typed build config: flag names in config files, typed detector options, a saved config that
can be passed back, and a fingerprint that does not depend on where the output lives (issue 12, 15)."""

from __future__ import annotations

import json
import shutil

import pyarrow.parquet as pq
import pytest
from conftest import run_cli

from syfis.builder.config import AnnotationsOptions, BuildConfig, ClipOptions, resolve_config
from syfis.errors import DataError, SyfisError


def test_flag_names_with_dashes_or_underscores_set_the_typed_fields():
    config = resolve_config({"theta-h": 20, "clip-model": "RN50", "top_k": 2, "hard-negatives": 0}, {})
    assert config.theta_h == 20 and config.top_k == 2 and config.hard_negatives == 0
    assert config.detector_options == ClipOptions(clip_model="RN50")
    assert config.detector_options.detector_kwargs() == {"model": "RN50"}
    # The command line refines the file; an option left unset (None) keeps the file's value.
    cli = {"seed": None, "negatives": 5, "annotations": "bb"}
    config = resolve_config({"seed": 3, "mapping": "m.tsv"}, cli)
    assert (config.seed, config.negatives) == (3, 5)
    assert config.detector_options == AnnotationsOptions(annotations="bb", mapping="m.tsv")


@pytest.mark.parametrize(
    ("file", "named"),
    [
        ({"detector_options": {"top_kk": 1}}, "top_kk"),
        ({"theta_hh": 1}, "theta_hh"),
        ({"detector": "clip", "detector_options": {"mapping": "m.tsv"}}, "mapping"),
        ({"negatives": "3"}, "negatives"),
        ({"workers": True}, "workers"),
    ],
)
def test_unknown_or_mistyped_keys_are_errors_naming_them(file, named):
    with pytest.raises(DataError) as e:
        resolve_config(file, {}, source="build.yaml")
    text = str(e.value)
    assert "build.yaml" in text and named in text


def test_options_of_two_detectors_or_the_wrong_one_are_refused():
    with pytest.raises(DataError, match="two detectors"):
        resolve_config({"views": "v", "mapping": "m"}, {})
    with pytest.raises(SyfisError, match="views.*not an option of the annotations detector"):
        resolve_config({"views": "v"}, {"detector": "annotations"})
    with pytest.raises(SyfisError, match="unknown detector 'yolo'"):
        BuildConfig(detector="yolo")


def test_config_is_frozen_and_checked():
    config = BuildConfig()
    with pytest.raises(AttributeError):
        config.seed = 1  # type: ignore[misc]
    with pytest.raises(SyfisError, match="--hard-negatives"):
        BuildConfig(negatives=1, hard_negatives=2)
    assert BuildConfig().phrase_temperature == 0.5
    for bad in (-0.1, 1.5):
        with pytest.raises(SyfisError, match="--phrase-temperature must be between 0"):
            BuildConfig(phrase_temperature=bad)


def test_unknown_detector_option_in_a_config_file_fails_naming_it(tmp_path):
    bad = tmp_path / "build.yaml"
    bad.write_text("detector_options:\n  top_kk: 1\n")
    result = run_cli("build", "--split", "train", "--config", bad, "--out", tmp_path / "o")
    text = " ".join(result.output.split())
    assert result.exit_code == 1 and "top_kk" in text and "top_k" in text.replace("top_kk", "")


def test_saved_config_is_the_resolved_one_and_can_be_passed_back(tmp_path, monkeypatch):
    config = tmp_path / "build.yaml"
    config.write_text("theta-h: 25\nseed: 2\ndetector: annotations\n")
    out = tmp_path / "o"
    result = run_cli("build", "--split", "val_unseen", "--config", config, "--out", out)
    assert result.exit_code == 0, result.output
    entry = json.loads((out / "meta" / "info.json").read_text())["splits"]["val_unseen"]
    saved = entry["config"]
    assert saved["theta_h"] == 25 and saved["theta_e"] == 7.5 and saved["seed"] == 2  # 7.5°: the paper rule
    assert saved["num_shards"] == 1 and saved["detector"] == "annotations"
    assert saved["detector_options"]["annotations"].endswith("reverie_bbox")
    # Its paths are portable (relative to the dataset inside it, ~/… under home): passed back from OUT.
    assert saved["out"] == "." and saved["landmark_table"] == "landmarks/annotations.parquet"
    again = tmp_path / "saved.json"
    again.write_text(json.dumps(saved))
    monkeypatch.chdir(out)
    result = run_cli("build", "--split", "val_unseen", "--config", again)
    assert result.exit_code == 0, result.output
    assert "resuming: 1 of 1 shards" in result.output  # same rows: the complete shard is kept


def test_moved_output_keeps_complete_shards_and_a_damaged_shard_is_rebuilt(tmp_path):
    out = tmp_path / "a"
    assert run_cli("build", "--split", "train", "--out", out, "--landmark-rule", "paper").exit_code == 0
    shard = out / "data" / "train-00000-of-00001.parquet"
    original = shard.read_bytes()
    moved = tmp_path / "b"
    shutil.copytree(out, moved)
    result = run_cli("build", "--split", "train", "--out", moved, "--landmark-rule", "paper")
    assert result.exit_code == 0 and "resuming: 1 of 1 shards" in result.output, result.output
    # inspect --validate's advice for a truncated shard: rerun the build with the same --out.
    damaged = moved / "data" / shard.name
    damaged.write_bytes(original[: len(original) // 2])
    assert "rerun `syfis build` with the same --out" in run_cli("inspect", moved, "--validate").output
    result = run_cli("build", "--split", "train", "--out", moved, "--landmark-rule", "paper")
    assert result.exit_code == 0, result.output
    assert damaged.read_bytes() == original
    assert pq.read_table(damaged).num_rows == 1705


def _double(x: int) -> int:
    if x == 3:
        raise DataError("input.json", "record 3", "bad record")
    return 2 * x


def test_executor_runs_items_in_workers_and_raises_their_errors():
    from syfis.builder.executor import Executor

    assert sorted(Executor(_double, [1, 2, 4], workers=2).results()) == [2, 4, 8]
    with pytest.raises(SyfisError, match="input.json.*record 3.*bad record"):
        list(Executor(_double, [1, 3, 4], workers=2).results())


def test_a_failed_build_leaves_no_folder_and_no_spill(tmp_path):
    out = tmp_path / "o"
    result = run_cli("build", "--split", "nosuchsplit", "--out", out)
    assert result.exit_code == 1 and "no R2R file for split 'nosuchsplit'" in " ".join(result.output.split())
    assert not out.exists()
    assert run_cli("build", "--split", "val_unseen", "--out", out).exit_code == 0
    assert not list((out / "meta").glob(".spill-*"))  # the spill is removed after a build


def test_clip_feature_options_reach_the_detector(tmp_path):
    """i13a's --feature-stage travels in ClipOptions to the clip detector, which checks it; the failed
    build leaves no folder (not even its lock files)."""
    features = tmp_path / "views.tsv"
    features.write_text("")
    existing = tmp_path / "existing"
    existing.mkdir()
    (existing / "notes.txt").write_text("mine")
    for out in (tmp_path / "o", existing):  # --overwrite: write beside the user's notes.txt (issue 28)
        result = run_cli("build", "--split", "val_unseen", "--detector", "clip", "--image-embeddings",
                         features, "--clip-model", "ViT-B-32", "--clip-pretrained", "random",
                         "--feature-stage", "nope", "--out", out, "--overwrite")
        assert result.exit_code == 1
        assert "--feature-stage 'nope': expected one of auto, joint, pre-ln-post, pre-proj" in result.output
    assert not (tmp_path / "o").exists()
    # its meta/ (with the locks) and the ownership record removed
    assert [p.name for p in existing.iterdir()] == ["notes.txt"]
