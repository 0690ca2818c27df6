"""Pre-training on a tiny SyFiS-format dataset: batches, checkpoints, exact resume, bad input, CLI, DDP."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import REPO, run_cli
from test_translator_toy import make_toy_dataset

from syfis.errors import DataError
from syfis.features.stores import open_features, write_hdf5_features
from syfis.text.vocab import PAD_ID, Vocab
from syfis.translator.checkpoint import load_checkpoint, load_translator
from syfis.translator.config import load_config
from syfis.translator.data import (
    SKIP_NO_FEATURES,
    TranslatorDataset,
    build_examples,
    collate,
    read_rows,
)
from syfis.translator.train import StepBatches, train

TINY = {"hidden": 16, "embed": 8, "steps": 6, "batch_size": 4, "eval_every": 0, "checkpoint_every": 0,
        "log_every": 2, "eval_max_examples": 16}


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    return make_toy_dataset(tmp_path_factory.mktemp("toy"))


def _config(**kw):
    return load_config("small", **{**TINY, **kw})


def test_collate_lays_out_texts_and_masks(toy):
    data, feats = toy
    store = open_features(feats)
    rows = read_rows(data, "train")
    rows[1] = {**rows[1], "anchor": None}
    vocab = Vocab.build([rows[0]["positive"], rows[1]["positive"]])
    examples, report = build_examples(rows[:2], vocab, store)
    assert report.kept == 2
    batch = collate([TranslatorDataset(examples, store)[i] for i in range(2)])
    n0 = len(examples[0].negatives)
    assert batch["positive_rows"].tolist() == [0, 2 + n0]
    assert batch["anchor_rows"].tolist() == [1, -1]
    # the second step has no anchor: none of its triples is real
    assert not batch["negative_mask"][1].any()
    assert batch["negative_mask"][0].sum().item() == n0
    # SIG targets are the positive shifted by one, ending in EOS, padding ignored
    pos = batch["tokens"][0]
    tgt = batch["targets"][0]
    valid = int((pos != PAD_ID).sum())
    assert tgt[: valid - 1].tolist() == pos[1:valid].tolist() and tgt[valid:].eq(PAD_ID).all()
    # candidate views: visual feature of the view ⊕ angle feature
    ex = examples[0]
    np.testing.assert_array_equal(batch["cand_feats"][0, : len(ex.views), :32].numpy(),
                                  store[ex.key][ex.views])
    assert batch["cand_mask"][0].sum().item() == len(ex.views)


def test_step_batches_are_a_function_of_the_step():
    a = StepBatches(50, 8, seed=3)
    b = StepBatches(50, 8, seed=3, start_step=7)
    first = [next(it) for it in [iter(a)] for _ in range(10)]
    assert first[7:10] == [next(it) for it in [iter(b)] for _ in range(3)]
    # an epoch covers distinct examples; two ranks never share one
    epoch = [i for s in range(a.steps_per_epoch) for i in a.batch_at(s)]
    assert len(set(epoch)) == len(epoch) == 48
    r0 = {i for s in range(3) for i in StepBatches(50, 8, 3, rank=0, world=2).batch_at(s)}
    r1 = {i for s in range(3) for i in StepBatches(50, 8, 3, rank=1, world=2).batch_at(s)}
    assert not r0 & r1


def test_checkpoint_round_trips_bit_exactly_and_resume_is_exact(toy, tmp_path):
    data, feats = toy
    half = train(data, feats, tmp_path / "b", config=_config(steps=4))
    ckpt = load_checkpoint(half)
    model, vocab, _ = load_translator(half)
    for name, tensor in model.state_dict().items():
        assert torch.equal(tensor, ckpt["model"][name]), name
    assert ckpt["step"] == 4 and ckpt["config"]["hidden"] == 16 and ckpt["features"]["dim"] == 32
    assert vocab.tokens == ckpt["vocab"] and "sofa" in vocab.index
    assert ckpt["optimizer"]["state"], "optimizer moments are saved"
    from syfis.translator.checkpoint import save_checkpoint

    again = save_checkpoint(tmp_path / "again.pt", model=model, optimizer=None, vocab=vocab, step=4,
                            features=ckpt["features"])
    for name, tensor in load_checkpoint(again)["model"].items():
        assert torch.equal(tensor, ckpt["model"][name])
    log = [json.loads(line) for line in (tmp_path / "b" / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log if "loss" in r] == [2, 4]
    assert (tmp_path / "b" / "curve.png").stat().st_size > 0

    # 8 steps straight == 4 steps + resume + 4 steps, bit for bit
    straight = load_checkpoint(train(data, feats, tmp_path / "a", config=_config(steps=8), curve=False))
    resumed = load_checkpoint(train(data, feats, tmp_path / "b", config=_config(), resume=half, steps=8,
                                    curve=False))
    assert resumed["step"] == 8
    for name, tensor in straight["model"].items():
        assert torch.equal(tensor, resumed["model"][name]), name
    assert not torch.equal(straight["model"]["attention.weight"], ckpt["model"]["attention.weight"])


def test_training_then_eval_cli_reports_metrics(toy, tmp_path):
    data, feats = toy
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text("".join(f"{k}: {v}\n" for k, v in TINY.items()))
    res = run_cli("train-translator", "--data", data, "--features", feats, "--preset", "small",
                  "--config", cfg, "--val-split", "val_unseen", "--out", tmp_path / "run", "--steps", 4)
    assert res.exit_code == 0, res.output
    res = run_cli("eval-translator", tmp_path / "run" / "checkpoint.pt", "--data", data,
                  "--split", "val_unseen", "--json", tmp_path / "m.json")
    assert res.exit_code == 0, res.output
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert metrics["step"] == 4 and metrics["examples"] == 24 and metrics["landmark_steps"] == 24
    for key in ("sig_token_accuracy", "dsl_ranking_accuracy", "landmark_accuracy"):
        assert 0.0 <= metrics[key] <= 1.0
    assert metrics["sig_perplexity"] > 1.0
    log = (tmp_path / "run" / "log.jsonl").read_text()
    assert '"eval": "val_unseen"' in log


def test_missing_columns_and_missing_features_are_reported(toy, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    data, feats = toy
    bad = tmp_path / "bad"
    (bad / "data").mkdir(parents=True)
    pq.write_table(pa.table({"scan": ["s"], "viewpoint": ["v"]}),
                   bad / "data" / "train-00000-of-00001.parquet")
    with pytest.raises(DataError, match="lacks columns the translator needs: step, agent_view"):
        read_rows(bad, "train")
    with pytest.raises(DataError, match="no shards for this split.*splits present: train, val_unseen"):
        read_rows(data, "val_seen")
    # features of one viewpoint missing: its steps are skipped, counted and named
    store = open_features(feats)
    partial = tmp_path / "partial.h5"
    write_hdf5_features(partial, {k: store[k] for k in store if k != "houseA_vp000"})
    rows = read_rows(data, "train")
    examples, report = build_examples(rows, Vocab.build(["x"]), open_features(partial))
    missing = sum(1 for r in rows if r["scan"] == "houseA" and r["viewpoint"] == "vp000")
    assert report.counts[SKIP_NO_FEATURES] == missing > 0
    assert len(examples) == len(rows) - missing
    assert "houseA_vp000" in report.lines()[0]


def test_feature_dim_and_vocabulary_mismatch_are_errors(toy, tmp_path):
    data, feats = toy
    ckpt = train(data, feats, tmp_path / "run", config=_config(steps=2), curve=False)
    store = open_features(feats)
    narrow = tmp_path / "narrow.h5"
    write_hdf5_features(narrow, {k: store[k][:, :16] for k in store})
    res = run_cli("eval-translator", ckpt, "--data", data, "--split", "val_unseen", "--features", narrow)
    assert res.exit_code == 1 and "features have 16 dimensions" in res.output
    with pytest.raises(DataError, match="features have 16 dimensions"):
        train(data, narrow, tmp_path / "run", config=_config(), resume=ckpt, steps=4)
    # resuming on a dataset with other words: another vocabulary
    other = tmp_path / "other"
    (other / "data").mkdir(parents=True)
    rows = read_rows(data, "train")
    import pyarrow as pa
    import pyarrow.parquet as pq

    renamed = [{**r, "positive": r["positive"] + " now"} for r in rows]
    pq.write_table(pa.Table.from_pylist(renamed), other / "data" / "train-00000-of-00001.parquet")
    with pytest.raises(DataError, match="vocabulary .* is not the one split 'train'"):
        train(other, feats, tmp_path / "run", config=_config(), resume=ckpt, steps=4)
    with pytest.raises(DataError, match="differs from the one given"):
        load_translator(ckpt, vocab=Vocab.build(["something else"]))


def test_ddp_two_cpu_processes(toy, tmp_path):
    data, feats = toy
    cfg = tmp_path / "tiny.json"
    cfg.write_text(json.dumps({**TINY, "steps": 3}))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    import socket

    with socket.socket() as sock:  # a free port, so parallel test runs do not collide
        sock.bind(("127.0.0.1", 0))
        port = str(sock.getsockname()[1])
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port", port,
           "-m", "syfis.cli.app", "train-translator", "--data", str(data), "--features", str(feats), "--out",
           str(tmp_path / "ddp"), "--preset", "small", "--config", str(cfg), "--no-curve"]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=180, cwd=REPO)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    ckpt = load_checkpoint(tmp_path / "ddp" / "checkpoint.pt")
    assert ckpt["step"] == 3 and len(ckpt["rng"]) == 2
    assert Path(tmp_path / "ddp" / "log.jsonl").read_text().count('"loss"') == 2


def test_on_a_sample_world_build_features_are_found_via_info_json(tmp_path):
    """The real pipeline: sample world with features -> `syfis build` -> the translator's examples."""
    from syfis.sample import build_sample_world

    world = build_sample_world(tmp_path / "world", features=True, num_train_houses=1, num_unseen_houses=1,
                               num_test_houses=1, paths_per_house=4)
    res = run_cli("build", "--split", "val_unseen", "--data-dir", world.root, "--out", tmp_path / "syfis")
    assert res.exit_code == 0, res.output
    from syfis.cli.train_translator import resolve_features

    feats = resolve_features(tmp_path / "syfis", None, "val_unseen")
    assert feats == world.features_dir / "sample_features.h5"
    rows = read_rows(tmp_path / "syfis", "val_unseen")
    store = open_features(feats)
    examples, report = build_examples(rows, Vocab.build(r["positive"] for r in rows), store)
    assert report.total == 0 and len(examples) == len(rows) > 0
    # every step is an example, the STOP step included, with the target view among its views
    assert {r["step"] for r in rows} >= {0, 1}
    for row, ex in zip(rows, examples, strict=True):
        assert row["target_view"] in ex.views and ex.positive
    with pytest.raises(DataError, match="no --features given"):
        resolve_features(tmp_path / "syfis", None, "train")


def test_checkpoint_whose_weights_do_not_fit_its_config_names_the_tensor(tmp_path):
    from syfis.translator.checkpoint import save_checkpoint
    from syfis.translator.config import TranslatorConfig
    from syfis.translator.model import Translator, TranslatorShape

    vocab = Vocab.build(["walk past the sofa"])
    shape = TranslatorShape(vocab_size=len(vocab), feature_dim=8)
    small = Translator(TranslatorConfig(hidden=16, embed=8), shape)
    path = save_checkpoint(tmp_path / "t.pt", model=small, optimizer=None, vocab=vocab, step=0,
                           features={"dim": 8, "file_dim": 8, "path": "f.h5"})
    ckpt = torch.load(path, weights_only=False)
    ckpt["config"] = {**ckpt["config"], "hidden": 24}
    torch.save(ckpt, path)
    wider = Translator(TranslatorConfig(hidden=24, embed=8), shape).state_dict()
    first = next(k for k, v in small.state_dict().items() if v.shape != wider[k].shape)
    with pytest.raises(DataError, match=r"tensor has shape \(\d+.*but the model's is") as err:
        load_translator(path)
    assert err.value.problem.file == str(path) and err.value.problem.record == first
