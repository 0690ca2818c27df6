"""Nothing ends "successfully" with (almost) nothing (issue 20 items 1-6), each met the way a user meets
it: a real ``syfis`` process, its exit status and its one warning or error line."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from conftest import REPO
from test_env import tiny_world

ENV = {**os.environ, "COLUMNS": "200", "PYTHONPATH": str(REPO), "HF_HUB_OFFLINE": "1"}


def _syfis(*args, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "syfis.cli.app", *map(str, args)], capture_output=True,
                          text=True, env=env or ENV, cwd=REPO, timeout=600)


def _one_error(res: subprocess.CompletedProcess) -> str:
    assert res.returncode == 1 and "Traceback" not in res.stderr, res.stderr
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    return lines[0]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return tiny_world(tmp_path_factory.mktemp("loud") / "data")


# --- item 2: an --aug file that adds no episode -----------------------------------------------------------


def test_aug_file_that_adds_no_episode_is_an_error(data, tmp_path):
    # what `syfis paths` writes: R2R records with "instructions": []
    records = json.loads(data.r2r_file("train").read_text())
    paths = tmp_path / "paths.json"
    paths.write_text(json.dumps([{**r, "instructions": []} for r in records]))
    out = tmp_path / "run"
    res = _syfis("train-agent", "--data-dir", data.root, "--aug", paths, "--out", out, "--iters", 1)
    line = _one_error(res)
    assert line.startswith(f"error: {paths}: no episode of this file can be trained on: 2 of 2 skipped "
                           "because episode does not match the data: empty instruction list"), line
    assert "a `syfis paths` file lists paths only" in line
    assert not out.exists() or not any(out.iterdir())


# --- item 3: non-positive budgets -------------------------------------------------------------------------


@pytest.mark.parametrize("iters", [-3, 0])
def test_train_agent_refuses_a_non_positive_iteration_budget(data, tmp_path, iters):
    out = tmp_path / "run"
    res = _syfis("train-agent", "--data-dir", data.root, "--out", out, "--iters", iters)
    line = _one_error(res)
    assert f"iters must be at least 1, got {iters} (--iters" in line, line
    assert not (out / "latest.pt").exists() and not (out / "best.pt").exists()


def test_train_translator_refuses_zero_steps(tmp_path):
    out = tmp_path / "run"
    res = _syfis("train-translator", "--data", tmp_path, "--features", tmp_path / "f.h5", "--out", out,
                 "--steps", 0)
    line = _one_error(res)
    assert "steps must be at least 1, got 0 (--steps" in line, line
    assert not (out / "checkpoint.pt").exists()


# --- item 4: a translator pre-trained on another language branch ------------------------------------------


@pytest.fixture(scope="module")
def recipe(data, tmp_path_factory):
    """A baseline agent checkpoint, and a translator pre-trained (here: assembled) on its language branch,
    as docs/agent.md's steps 1 and 2 make them."""
    import torch
    from test_agent_train import TINY

    from syfis.agent.checkpoint import save_checkpoint as save_agent
    from syfis.agent.config import AgentConfig
    from syfis.agent.model import NavigationAgent
    from syfis.text.encoder import TextCodec, load_text_encoder
    from syfis.text.tokenizer import WordTokenizer
    from syfis.translator.checkpoint import save_checkpoint as save_translator
    from syfis.translator.config import TranslatorConfig
    from syfis.translator.model import Translator, TranslatorShape
    from syfis.world.episodes import read_episodes

    root = tmp_path_factory.mktemp("recipe")
    texts = [t for ep in read_episodes(data.r2r_file("train")) for t in ep.instructions]
    tokenizer = WordTokenizer.build(texts)
    torch.manual_seed(5)
    base = NavigationAgent(AgentConfig(**TINY), len(tokenizer), 136)
    base_ckpt = save_agent(root / "base.pt", model=base, optimizer=None, tokenizer=tokenizer, iteration=1,
                           features={"dim": 8, "file_dim": 8, "path": "tiny.h5"}, translator=None)
    encoder, tok, info = load_text_encoder(base_ckpt)
    translator = Translator(TranslatorConfig(hidden=32, embed=16),
                            TranslatorShape(len(tok), feature_dim=8, text_dim=32))
    translator.attach_text_encoder(encoder, tok.pad_id, tok.cls_id, tok.sep_id)
    tr_ckpt = save_translator(root / "translator.pt", model=translator, optimizer=None,
                              vocab=TextCodec(tok), step=1, text_encoder=info,
                              features={"dim": 8, "file_dim": 8, "path": "tiny.h5"})
    cfg = root / "tiny.yaml"
    cfg.write_text("".join(f"{k}: {v}\n" for k, v in {**TINY, "iters": 1, "eval_every": 0}.items()))
    return base, base_ckpt, tr_ckpt, cfg


def test_translator_checkpoint_records_the_digest_of_its_encoder(recipe):
    import torch

    from syfis.agent.checkpoint import language_branch_digest, load_pretrained_translator
    from syfis.runtime.checkpointing import state_digest

    base, base_ckpt, tr_ckpt, _ = recipe
    recorded = torch.load(tr_ckpt, weights_only=True)["text_encoder"]["digest"]
    # by hand: the baseline's embeddings and language layers, named as the encoder names them
    branch = {k[len("vln_bert."):]: v for k, v in base.state_dict().items()
              if k.startswith(("vln_bert.embeddings.", "vln_bert.lalayer."))}
    assert recorded == state_digest(branch) == language_branch_digest(base)
    _, info, _ = load_pretrained_translator(tr_ckpt)
    assert info.encoder_digest == recorded and info.encoder_source == str(base_ckpt)


def test_train_agent_refuses_a_translator_of_another_language_branch(data, recipe, tmp_path):
    _, base_ckpt, tr_ckpt, cfg = recipe
    common = ("train-agent", "--data-dir", data.root, "--config", cfg, "--translator", tr_ckpt)
    # without --pretrained the agent's branch is fresh: not the one the translator read
    res = _syfis(*common, "--out", tmp_path / "fresh")
    line = _one_error(res)
    assert line.startswith(f"error: {tr_ckpt} [text_encoder]: the translator was pre-trained on the language "
                           f"branch of {base_ckpt} (sha256:"), line
    assert "but this agent starts from fresh weights (no --pretrained)" in line
    assert f"pass --pretrained {base_ckpt}" in line and "--allow-encoder-mismatch" in line
    assert not (tmp_path / "fresh" / "latest.pt").exists()
    # the recipe: --pretrained the branch it was pre-trained on; no warning
    res = _syfis(*common, "--pretrained", base_ckpt, "--out", tmp_path / "recipe")
    assert res.returncode == 0, res.stderr
    assert "warning" not in res.stderr and "pre-trained on the language branch" not in res.stderr
    # --allow-encoder-mismatch: trains, with one loud warning line
    res = _syfis(*common, "--allow-encoder-mismatch", "--out", tmp_path / "allowed")
    assert res.returncode == 0, res.stderr
    warnings = [ln for ln in res.stderr.splitlines() if ln.startswith("warning: ")]
    assert len(warnings) == 1 and "the translator was pre-trained on the language branch" in warnings[0]
    # --resume: fine-tuning has moved the branch on purpose; no check, no flag needed
    from syfis.agent.config import load_config
    from syfis.agent.train import TrainSetup, train

    train(load_config("small", cfg, iters=2), TrainSetup(data.root, tmp_path / "allowed", translator=tr_ckpt,
                                                         resume=True), progress=False)


# --- item 5: a malformed meta/info.json -------------------------------------------------------------------


@pytest.mark.parametrize("text, reason", [('{"format": "syfis", "splits": {', "malformed JSON"),
                                          ('["not", "an", "object"]', "")])
def test_inspect_stops_on_a_malformed_info_json(tmp_path, text, reason):
    from test_inspect_fixtures import write_fake_dataset

    dataset = write_fake_dataset(tmp_path / "ds", layout={"train": (10, 2)})
    assert _syfis("inspect", dataset).returncode == 0  # the healthy dataset summarises
    info = dataset / "meta" / "info.json"
    info.write_text(text)
    line = _one_error(_syfis("inspect", dataset))
    assert line.startswith(f"error: {info}: {reason}"), line


# --- items 1 and 6: a build that yields few rows, trajectories left out -----------------------------------


@pytest.fixture(scope="module")
def world_root():
    from syfis.sample import default_sample_world

    return default_sample_world().root


def _warnings(res: subprocess.CompletedProcess) -> list[str]:
    return [line for line in res.stderr.splitlines() if line.startswith("warning: ")]


def test_a_build_with_few_rows_warns_and_strict_or_min_rows_fail(world_root, tmp_path):
    # boxes for one view file in 16: most target views are unknown to the landmark table
    boxes = tmp_path / "few_boxes"
    boxes.mkdir()
    for f in sorted((world_root / "reverie_bbox").iterdir())[15::16]:
        (boxes / f.name).write_bytes(f.read_bytes())
    # the paper rule leaves out steps without a distinctive landmark (the default rule writes them as
    # motion-only rows, counted in its tiers)
    args = ["build", "--split", "val_seen", "--detector", "annotations", "--annotations", boxes,
            "--landmark-rule", "paper"]
    res = _syfis(*args, "--out", tmp_path / "out")
    assert res.returncode == 0, res.stderr
    [line] = _warnings(res)
    # 28 of 412 steps become rows (6.8 %, below the annotations detector's 10 %)
    assert line.startswith("warning: split val_seen has 28 rows from 412 steps (6.8%, below 10%); most left "
                           "out: target_view_not_detected: 383 — the landmark table has no labels"), line
    assert line.endswith("(--strict makes this an error)")
    strict = _one_error(_syfis(*args, "--out", tmp_path / "strict", "--strict"))
    assert strict.startswith("error: split val_seen has 28 rows from 412 steps (6.8%, below 10%)"), strict
    few = _one_error(_syfis(*args, "--out", tmp_path / "few", "--min-rows", 100))
    assert few.startswith("error: split val_seen has 28 rows from 412 steps (6.8%; --min-rows 100)"), few
    # a build with its full boxes (331 of 412 steps) says nothing
    res = _syfis("build", "--split", "val_seen", "--out", tmp_path / "full")
    assert res.returncode == 0 and not _warnings(res), res.stderr


def test_a_scan_without_its_graph_is_one_warning_line(world_root, tmp_path):
    data = tmp_path / "data"
    (data / "connectivity").mkdir(parents=True)
    for entry in world_root.iterdir():
        if entry.name != "connectivity":
            (data / entry.name).symlink_to(entry)
    for graph in (world_root / "connectivity").iterdir():
        if not graph.name.startswith("QTlJiSD3Crv"):
            (data / "connectivity" / graph.name).write_bytes(graph.read_bytes())
    res = _syfis("build", "--split", "val_seen", "--data-dir", data, "--out", tmp_path / "out")
    assert res.returncode == 0, res.stderr
    [line] = _warnings(res)
    assert line == ("warning: 8 trajectories of split val_seen left out: unknown_scan (e.g. path_id 41: scan "
                    "'QTlJiSD3Crv' has no connectivity file) — the data dir has no connectivity graph for "
                    "these scans: add connectivity/<scan>_connectivity.json, or pass the --data-dir the "
                    "trajectories were made on"), line


def test_a_default_rule_build_that_names_few_landmarks_warns_and_strict_fails(world_root, tmp_path):
    # the default rule writes every step, so a landmark table missing most views shows as motion-only rows
    boxes = tmp_path / "few_boxes"
    boxes.mkdir()
    for f in sorted((world_root / "reverie_bbox").iterdir())[15::16]:
        (boxes / f.name).write_bytes(f.read_bytes())
    args = ["build", "--split", "val_seen", "--detector", "annotations", "--annotations", boxes]
    res = _syfis(*args, "--out", tmp_path / "out")
    assert res.returncode == 0, res.stderr
    [line] = _warnings(res)
    tiers = json.loads((tmp_path / "out" / "meta" / "info.json").read_text())["splits"]["val_seen"]["tiers"]
    motion = tiers["motion_only"]
    assert sum(tiers.values()) == 412 and motion > 206  # every step is a row; most of them motion-only
    assert line.startswith(f"warning: split val_seen: {motion} of its 412 rows ({motion / 412:.1%}, above "
                           "50%) name no landmark (tier motion_only); most: target_view_not_detected: "), line
    assert "the landmark table has no labels" in line and line.endswith("(--strict makes this an error)")
    strict = _one_error(_syfis(*args, "--out", tmp_path / "strict", "--strict"))
    assert strict.startswith(f"error: split val_seen: {motion} of its 412 rows"), strict
