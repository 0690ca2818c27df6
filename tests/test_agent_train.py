"""Agent training: translator loading, losses, exact resume, CLI train/eval, scoring files, DDP on gloo."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
from conftest import REPO, run_cli
from test_env import tiny_world

from syfis.agent.checkpoint import load_checkpoint, load_pretrained_translator
from syfis.agent.config import AgentConfig
from syfis.agent.model import NavigationAgent
from syfis.agent.train import Dist, TrainSetup, batch_indices, train
from syfis.translator.checkpoint import save_checkpoint as save_translator
from syfis.translator.config import TranslatorConfig
from syfis.translator.model import Translator, TranslatorShape
from syfis.translator.tokenizer import Vocab

torch.set_num_threads(1)

TINY = dict(
    hidden=32,
    heads=4,
    intermediate=64,
    la_layers=1,
    vl_layers=1,
    max_positions=64,
    batch_size=2,
    lr=1e-3,
    log_every=1,
    eval_every=2,
    checkpoint_every=2,
    iters=4,
)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    root = tmp_path_factory.mktemp("agent")
    data = tiny_world(root / "data")
    vocab = Vocab.build(["walk forward past the sofa . turn right and stop at the lamp go up then back left"])
    torch.manual_seed(1)
    translator = Translator(TranslatorConfig(hidden=32, embed=16), TranslatorShape(len(vocab), feature_dim=8))
    ckpt = save_translator(
        root / "translator.pt",
        model=translator,
        optimizer=None,
        vocab=vocab,
        step=7,
        features={"dim": 8, "file_dim": 8, "path": "tiny.h5"},
    )
    return root, data, ckpt


def test_pretrained_translator_is_the_one_loaded(world):
    root, data, ckpt_path = world
    reference = torch.load(ckpt_path, weights_only=False)["model"]
    translator, info = load_pretrained_translator(ckpt_path)
    agent = NavigationAgent(AgentConfig(**{k: v for k, v in TINY.items()}), 20, 136, translator)
    agent_state = agent.state_dict()
    assert {k[len("translator.") :] for k in agent_state if k.startswith("translator.")} == set(reference)
    for key, value in reference.items():
        assert torch.equal(agent_state["translator." + key], value), key
    # and it survives into the agent's training checkpoint unchanged when nothing is learned
    out = root / "lr0"
    train(
        AgentConfig(**{**TINY, "iters": 1, "lr": 0.0, "eval_every": 0}),
        TrainSetup(data.root, out, translator=ckpt_path),
        progress=False,
    )
    saved = load_checkpoint(out / "latest.pt")["model"]
    for key, value in reference.items():
        assert torch.equal(saved["translator." + key], value), key


def test_batches_are_disjoint_across_ranks_and_cover_epochs():
    a = batch_indices(10, 0, 3, Dist(0, 2), seed=0)
    b = batch_indices(10, 0, 3, Dist(1, 2), seed=0)
    assert not set(a) & set(b)
    whole = [i for it in range(5) for i in batch_indices(10, it, 2, Dist(), seed=0)]
    assert sorted(whole) == list(range(10))  # one epoch = a permutation


def test_training_logs_losses_and_resumes_exactly(world):
    root, data, ckpt_path = world
    config = AgentConfig(**TINY)
    straight = root / "straight"
    summary = train(config, TrainSetup(data.root, straight, translator=ckpt_path), progress=False)
    assert summary["skipped"] and "no features" in summary["skipped"][0]
    logs = [json.loads(line) for line in (straight / "log.jsonl").read_text().splitlines()]
    first = logs[0]["train"]
    assert {"il", "rl", "sig", "ss", "loss"} <= set(first)
    assert first["ss_tokens"] > 0 and first["sig_tokens"] > 0  # FG-R2R alignment reaches the losses
    assert [r["eval"]["iter"] for r in logs if "eval" in r] == [2, 4]
    split = root / "split"
    train(
        AgentConfig(**{**TINY, "iters": 2}),
        TrainSetup(data.root, split, translator=ckpt_path),
        progress=False,
    )
    with pytest.raises(Exception, match="already holds a run"):
        train(config, TrainSetup(data.root, split, translator=ckpt_path), progress=False)
    train(config, TrainSetup(data.root, split, translator=ckpt_path, resume=True), progress=False)
    a = load_checkpoint(straight / "latest.pt")
    b = load_checkpoint(split / "latest.pt")
    assert a["iteration"] == b["iteration"] == 4
    for key, value in a["model"].items():
        assert torch.equal(value, b["model"][key]), key


def test_cli_train_eval_and_score(world, tmp_path):
    root, data, _ = world
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text("".join(f"{k}: {v}\n" for k, v in {**TINY, "iters": 2, "rl_weight": 0.0}.items()))
    out = tmp_path / "run"
    result = run_cli("train-agent", "--data-dir", data.root, "--config", cfg, "--out", out, "--iters", "2")
    assert result.exit_code == 0, result.output
    assert "SPL" in result.output and (out / "latest.pt").is_file() and (out / "best.pt").is_file()
    preds = tmp_path / "pred.json"
    result = run_cli(
        "eval-agent",
        out / "latest.pt",
        "--data-dir",
        data.root,
        "--out",
        preds,
        "--metrics-out",
        tmp_path / "m.json",
    )
    assert result.exit_code == 0, result.output
    records = json.loads(preds.read_text())
    assert sorted(r["instr_id"] for r in records) == ["4_0", "4_1"]
    assert all(r["trajectory"][0][0] == "a00" for r in records)
    metrics = json.loads((tmp_path / "m.json").read_text())
    # the file scores to the same numbers as the agent's own evaluation
    result = run_cli(
        "eval-agent",
        "--predictions",
        preds,
        "--data-dir",
        data.root,
        "--allow-missing",
        "--metrics-out",
        tmp_path / "m2.json",
    )
    assert result.exit_code == 0, result.output
    assert json.loads((tmp_path / "m2.json").read_text()) == metrics
    # without --allow-missing the instruction the agent could not run is named
    result = run_cli("eval-agent", "--predictions", preds, "--data-dir", data.root)
    assert result.exit_code == 1 and "3_0" in result.output
    preds.write_text(json.dumps(records + [{"instr_id": "99_0", "trajectory": [["a00", 0, 0]]}]))
    result = run_cli("eval-agent", "--predictions", preds, "--data-dir", data.root, "--allow-missing")
    assert result.exit_code == 1 and "99_0" in result.output


def test_ddp_two_gloo_processes(world, tmp_path):
    root, data, ckpt_path = world
    script = tmp_path / "ddp_train.py"
    script.write_text(
        textwrap.dedent(f"""
        import os, torch
        torch.set_num_threads(1)
        from syfis.agent.config import AgentConfig
        from syfis.agent.train import TrainSetup, train
        cfg = AgentConfig(**{ {**TINY, "iters": 2, "eval_every": 0}!r})
        summary = train(cfg, TrainSetup({str(data.root)!r}, {str(tmp_path / "run")!r},
                                         translator={str(ckpt_path)!r}), progress=False)
        total = sum(float(p.double().sum()) for p in summary["model"].parameters())
        open({str(tmp_path)!r} + f"/rank{{os.environ['RANK']}}.txt", "w").write(repr(total))
    """)
    )
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(REPO))
    torchrun = Path(sys.executable).with_name("torchrun")
    proc = subprocess.run(
        [str(torchrun), "--standalone", "--nproc_per_node=2", str(script)],
        env=env,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    # gradients were averaged: both ranks hold the same weights after training on different batches
    assert (tmp_path / "rank0.txt").read_text() == (tmp_path / "rank1.txt").read_text()
    ckpt = load_checkpoint(tmp_path / "run" / "latest.pt")
    assert ckpt["iteration"] == 2 and len(ckpt["rng"]) == 2  # one RNG state per rank, for exact resume
    initial = sum(
        float(p.detach().double().sum())
        for p in NavigationAgent(
            AgentConfig(**TINY),
            len(ckpt["tokenizer"]["tokens"]),
            136,
            load_pretrained_translator(ckpt_path)[0],
        ).parameters()
    )
    assert float((tmp_path / "rank0.txt").read_text()) != initial


def test_sub_instruction_targets(world):
    from syfis.agent.rollout import EpisodeEncoder
    from syfis.agent.tokenizer import WordTokenizer
    from syfis.env import IGNORE, load_nav_episodes
    from syfis.features import open_features
    from syfis.translator.tokenizer import EOS_ID

    root, data, ckpt_path = world
    features = open_features(data.features_dir / "tiny.h5")
    eps, _ = load_nav_episodes(data.r2r_file("train"), data.graphs(), features, data.fgr2r_file("train"))
    tvocab = Vocab(torch.load(ckpt_path, weights_only=False)["vocab"])
    tok = WordTokenizer.build([e.instruction for e in eps])
    encoder = EpisodeEncoder(tok, 80, translator_vocab=tvocab)
    text = encoder.batch(eps[:1], torch.device("cpu"))
    span, valid, sig = encoder.sub_instruction_targets(eps[0], 0, text, path_index=0)
    words = eps[0].words  # walk forward past the sofa . turn right and stop at the lamp .
    n = len(words)
    assert valid.tolist() == [True] * n + [False]  # [SEP] is not a token of the instruction
    assert span.tolist() == [1.0] * 6 + [0.0] * (n - 6 + 1)
    ids = [tvocab.index[w] for w in words[1:6]]
    assert sig.tolist() == ids + [EOS_ID] + [IGNORE] * (n - 6 + 1)
    # the goal viewpoint: the second sub-instruction
    span, _, sig = encoder.sub_instruction_targets(eps[0], 0, text, path_index=3)
    assert span.tolist() == [0.0] * 6 + [1.0] * (n - 6) + [0.0]
    # blanked instructions and instructions without FG-R2R alignment have no targets
    assert encoder.sub_instruction_targets(eps[2], 0, encoder.batch(eps[2:3], torch.device("cpu")), 0) is None
    blank = EpisodeEncoder(tok, 80, blank=True, translator_vocab=tvocab)
    assert blank.sub_instruction_targets(eps[0], 0, blank.batch(eps[:1], torch.device("cpu")), 0) is None


def test_translator_reads_its_own_text_states_in_the_loop(world):
    """The pre-trained translator encodes the instruction with its own text LSTM (as in its pre-training),
    so its attention W and SIG / SS heads read the states they were trained on, not the agent's X."""
    from syfis.agent.rollout import EpisodeEncoder
    from syfis.agent.tokenizer import WordTokenizer
    from syfis.env import NavEnv, load_nav_episodes
    from syfis.features import open_features

    root, data, ckpt_path = world
    features = open_features(data.features_dir / "tiny.h5")
    eps, _ = load_nav_episodes(data.r2r_file("train"), data.graphs(), features, data.fgr2r_file("train"))
    translator, info = load_pretrained_translator(ckpt_path)
    tvocab = Vocab(info.vocab)
    tok = WordTokenizer.build([e.instruction for e in eps])
    config = AgentConfig(**{**TINY, "hidden": translator.config.hidden})
    agent = NavigationAgent(config, len(tok), features.dim + config.angle_dim, translator).eval()
    encoder = EpisodeEncoder(tok, 80, translator_vocab=tvocab)
    text = encoder.batch(eps[:2], torch.device("cpu"))
    state, ctx = agent.encode_language(text.ids, text.mask, text.translator_words, text.word_index_t)
    for b in range(2):
        words = torch.tensor([[tvocab.index.get(w, 1) for w in eps[b].words]])
        expected = translator.encode_text(words)[0]
        n = len(eps[b].words)
        torch.testing.assert_close(ctx.translator_text[b, :n], expected)  # one X position per word here
        assert float(ctx.translator_text[b, n:].detach().abs().sum()) == 0.0  # [SEP] and padding
    env = NavEnv(data.graphs(), features)
    obs = env.reset(eps[:2])
    out = agent.step(state, ctx, torch.zeros(2, 128), torch.from_numpy(obs.cand_feats),
                     torch.from_numpy(obs.cand_mask))
    torch.testing.assert_close(out.translator_text, ctx.translator_text)
    # without the translator's vocabulary the agent's own X is what the translator reads
    _, bare = agent.encode_language(text.ids, text.mask)
    assert bare.translator_text is None
