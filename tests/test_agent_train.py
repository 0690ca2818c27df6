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
from syfis.text.encoder import TextCodec, TextEncoder
from syfis.text.tokenizer import WordTokenizer
from syfis.translator.checkpoint import save_checkpoint as save_translator
from syfis.translator.config import TranslatorConfig
from syfis.translator.model import Translator, TranslatorShape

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


def states_translator(tokenizer: WordTokenizer, hidden: int = 32) -> tuple[Translator, dict]:
    """A translator as ``train-translator --text-encoder`` makes it: it reads TINY agents' token states
    and its frozen text encoder travels in its checkpoint."""
    config = AgentConfig(**TINY)
    translator = Translator(
        TranslatorConfig(hidden=hidden, embed=16), TranslatorShape(len(tokenizer), feature_dim=8, text_dim=32)
    )
    encoder = TextEncoder(config, len(tokenizer), tokenizer.pad_id)
    translator.attach_text_encoder(encoder, tokenizer.pad_id, tokenizer.cls_id, tokenizer.sep_id)
    return translator, {"config": config.to_dict(), "tokenizer": tokenizer.to_dict(), "source": "fixture"}


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A tiny data dir and a translator whose text encoder is random: the tests that train with it are
    not about the recipe, so they pass allow_encoder_mismatch (test_loud_endings covers the check)."""
    root = tmp_path_factory.mktemp("agent")
    data = tiny_world(root / "data")
    tokenizer = WordTokenizer.build(
        ["walk forward past the sofa . turn right and stop at the lamp go up then back left"]
    )
    torch.manual_seed(1)
    translator, info = states_translator(tokenizer)
    ckpt = save_translator(
        root / "translator.pt",
        model=translator,
        optimizer=None,
        vocab=TextCodec(tokenizer),
        step=7,
        features={"dim": 8, "file_dim": 8, "path": "tiny.h5"},
        text_encoder=info,
    )
    return root, data, ckpt


def _translator_tensors(ckpt_path) -> dict:
    """The translator's own tensors in its checkpoint (its text encoder stays behind: inside the agent
    it reads the agent's X)."""
    state = torch.load(ckpt_path, weights_only=False)["model"]
    return {k: v for k, v in state.items() if not k.startswith("text_encoder.")}


def test_pretrained_translator_is_the_one_loaded(world):
    root, data, ckpt_path = world
    reference = _translator_tensors(ckpt_path)
    assert len(reference) < len(torch.load(ckpt_path, weights_only=False)["model"])
    translator, info, tokenizer = load_pretrained_translator(ckpt_path)
    agent = NavigationAgent(AgentConfig(**{k: v for k, v in TINY.items()}), len(tokenizer), 136, translator)
    agent_state = agent.state_dict()
    assert {k[len("translator.") :] for k in agent_state if k.startswith("translator.")} == set(reference)
    for key, value in reference.items():
        assert torch.equal(agent_state["translator." + key], value), key
    # and it survives into the agent's training checkpoint unchanged when nothing is learned
    out = root / "lr0"
    train(
        AgentConfig(**{**TINY, "iters": 1, "lr": 0.0, "eval_every": 0}),
        TrainSetup(data.root, out, translator=ckpt_path, allow_encoder_mismatch=True),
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
    summary = train(config, TrainSetup(data.root, straight, translator=ckpt_path,
                                       allow_encoder_mismatch=True), progress=False)
    assert summary["skipped"] and "no features" in summary["skipped"][0]
    logs = [json.loads(line) for line in (straight / "log.jsonl").read_text().splitlines()]
    first = logs[0]["train"]
    assert {"il", "rl", "sig", "ss", "loss"} <= set(first)
    assert first["ss_tokens"] > 0 and first["sig_tokens"] > 0  # FG-R2R alignment reaches the losses
    assert [r["eval"]["iter"] for r in logs if "eval" in r] == [2, 4]
    split = root / "split"
    train(
        AgentConfig(**{**TINY, "iters": 2}),
        TrainSetup(data.root, split, translator=ckpt_path, allow_encoder_mismatch=True),
        progress=False,
    )
    with pytest.raises(Exception, match="already holds a run"):
        train(config, TrainSetup(data.root, split, translator=ckpt_path, allow_encoder_mismatch=True),
              progress=False)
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
    # a teleport (two consecutive viewpoints that are not an edge) is refused in one line naming both
    from syfis.world.episodes import read_episodes

    ep = next(e for e in read_episodes(data.r2r_file("val_unseen")) if "4_0" in e.instr_ids)
    graph = data.graphs()[ep.scan]
    start = ep.path[0]
    far = next(v for v in graph.viewpoints if v != start and graph.neighbors[v]
               and not graph.has_edge(start, v) and not graph.has_edge(v, start))
    preds.write_text(json.dumps([{"instr_id": "4_0", "trajectory": [[start, 0, 0], [far, 0, 0]]}]))
    result = run_cli("eval-agent", "--predictions", preds, "--data-dir", data.root, "--allow-missing")
    assert result.exit_code == 1
    assert "instr_id 4_0" in result.output and f"{start} -> {far} is not an edge" in result.output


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
                                         translator={str(ckpt_path)!r}, allow_encoder_mismatch=True),
                        progress=False)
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
    from syfis.features.stores import open_features
    from syfis.navigation.env import IGNORE
    from syfis.navigation.episodes import load_nav_episodes

    root, data, ckpt_path = world
    features = open_features(data.features_dir / "tiny.h5")
    eps, _ = load_nav_episodes(data.r2r_file("train"), data.graphs(), features, data.fgr2r_file("train"))
    tok = WordTokenizer.build([e.instruction for e in eps])
    encoder = EpisodeEncoder(tok, 80)
    text = encoder.batch(eps[:1], torch.device("cpu"))
    span, valid, sig = encoder.sub_instruction_targets(eps[0], 0, text, path_index=0)
    words = eps[0].words  # walk forward past the sofa . turn right and stop at the lamp .
    n = len(words)
    assert valid.tolist() == [True] * n + [False]  # [SEP] is not a token of the instruction
    assert span.tolist() == [1.0] * 6 + [0.0] * (n - 6 + 1)
    # SIG: the next token of the sub-instruction in the agent's own vocabulary, [SEP] after its last
    ids = [tok.vocab.index[w] for w in words[1:6]]
    assert sig.tolist() == ids + [tok.sep_id] + [IGNORE] * (n - 6 + 1)
    # the goal viewpoint: the second sub-instruction
    span, _, sig = encoder.sub_instruction_targets(eps[0], 0, text, path_index=3)
    assert span.tolist() == [0.0] * 6 + [1.0] * (n - 6) + [0.0]
    # blanked instructions and instructions without FG-R2R alignment have no targets
    assert encoder.sub_instruction_targets(eps[2], 0, encoder.batch(eps[2:3], torch.device("cpu")), 0) is None
    blank = EpisodeEncoder(tok, 80, blank=True)
    assert blank.sub_instruction_targets(eps[0], 0, blank.batch(eps[:1], torch.device("cpu")), 0) is None


def test_encoder_cache_is_keyed_by_the_instruction_not_its_id(world):
    """Augmentation files and R2R-Last reuse instr_ids: two instructions sharing one id keep their own
    tokens and SS / SIG labels."""
    import dataclasses

    from syfis.agent.rollout import EpisodeEncoder
    from syfis.features.stores import open_features
    from syfis.navigation.episodes import load_nav_episodes

    root, data, _ = world
    features = open_features(data.features_dir / "tiny.h5")
    eps, _ = load_nav_episodes(data.r2r_file("train"), data.graphs(), features, data.fgr2r_file("train"))
    tok = WordTokenizer.build([e.instruction for e in eps])
    first = eps[0]
    other_words = ["turn", "right", "and", "stop", "at", "the", "lamp", "."]
    twin = dataclasses.replace(first, instruction=" ".join(other_words), words=other_words,
                               chunks=[], word_labels=[])
    assert twin.instr_id == first.instr_id and twin.words != first.words
    encoder = EpisodeEncoder(tok, 80)
    a = encoder.batch([first], torch.device("cpu"))
    b = encoder.batch([twin], torch.device("cpu"))
    expected = [tok.cls_id] + [tok.vocab.index[w] for w in other_words] + [tok.sep_id]
    assert b.ids[0].tolist() == expected
    assert a.ids.shape[1] == len(first.words) + 2
    assert encoder.sub_instruction_targets(first, 0, a, 0) is not None
    assert encoder.sub_instruction_targets(twin, 0, b, 0) is None  # the twin has no alignment


def test_frozen_translator_gets_no_gradient_and_no_optimizer_slot(world):
    root, data, ckpt_path = world
    reference = _translator_tensors(ckpt_path)
    out = root / "frozen"
    summary = train(
        AgentConfig(**{**TINY, "iters": 2, "eval_every": 0, "freeze_translator": True, "lr": 1e-2}),
        TrainSetup(data.root, out, translator=ckpt_path, allow_encoder_mismatch=True),
        progress=False,
    )
    agent = summary["model"]
    assert all(not p.requires_grad and p.grad is None for p in agent.translator.parameters())
    assert not agent.translator.training  # no dropout either
    ckpt = load_checkpoint(out / "latest.pt")
    n_trainable = sum(1 for p in agent.parameters() if p.requires_grad)
    assert len(ckpt["optimizer"]["param_groups"][0]["params"]) == n_trainable
    for key, value in reference.items():
        assert torch.equal(ckpt["model"]["translator." + key], value), key
    # the split head and the backbone did learn
    fresh = root / "fresh"
    moving = train(
        AgentConfig(**{**TINY, "iters": 2, "eval_every": 0, "lr": 1e-2}),
        TrainSetup(data.root, fresh, translator=ckpt_path, allow_encoder_mismatch=True),
        progress=False,
    )["model"]
    assert any(
        not torch.equal(moving.state_dict()["translator." + k], v) for k, v in reference.items()
    )
    assert not torch.equal(agent.split_head[0].weight, moving.split_head[0].weight)


def test_cli_freeze_translator_flag(world, tmp_path):
    root, data, ckpt_path = world
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text("".join(f"{k}: {v}\n" for k, v in {**TINY, "iters": 1, "eval_every": 0}.items()))
    out = tmp_path / "run"
    result = run_cli("train-agent", "--data-dir", data.root, "--config", cfg, "--out", out,
                     "--translator", ckpt_path, "--freeze-translator", "--allow-encoder-mismatch")
    assert result.exit_code == 0, result.output
    assert load_checkpoint(out / "latest.pt")["config"]["freeze_translator"] is True


def test_words_mode_translator_is_refused(world, tmp_path):
    from syfis.text.vocab import Vocab

    root, data, _ = world
    vocab = Vocab.build(["walk forward past the sofa"])
    words = Translator(TranslatorConfig(hidden=32, embed=16), TranslatorShape(len(vocab), feature_dim=8))
    path = save_translator(tmp_path / "words.pt", model=words, optimizer=None, vocab=vocab, step=1,
                           features={"dim": 8, "file_dim": 8, "path": "tiny.h5"})
    with pytest.raises(Exception, match="--text-encoder"):
        load_pretrained_translator(path)


def test_il_is_summed_over_steps_and_divided_by_the_batch(world):
    """Recurrent VLN-BERT's normalisation: "batch" = "steps" x (live steps / batch size)."""
    from syfis.agent.rollout import EpisodeEncoder, teacher_rollout
    from syfis.features.stores import open_features
    from syfis.navigation.env import NavEnv
    from syfis.navigation.episodes import load_nav_episodes

    root, data, _ = world
    features = open_features(data.features_dir / "tiny.h5")
    eps, _ = load_nav_episodes(data.r2r_file("train"), data.graphs(), features, data.fgr2r_file("train"))
    tok = WordTokenizer.build([e.instruction for e in eps])
    env = NavEnv(data.graphs(), features)
    results = {}
    for norm in ("batch", "steps"):
        torch.manual_seed(0)
        agent = NavigationAgent(AgentConfig(**{**TINY, "il_norm": norm}), len(tok), 136).eval()
        results[norm] = teacher_rollout(agent, env, eps[:2], EpisodeEncoder(tok, 80), torch.device("cpu"))
    steps = results["batch"].stats["il_steps"]
    assert steps > 2
    torch.testing.assert_close(results["batch"].losses["il"], results["steps"].losses["il"] * steps / 2)


def test_gradient_clipping_bounds_the_navigator_only(world):
    """As Recurrent VLN-BERT / VLN-Trans clip vln_bert's parameters: not the critic, not the translator
    (their speaker, which holds the split projection)."""
    from syfis.agent.train import clipped_parameters

    tokenizer = WordTokenizer.build(["walk forward past the sofa"])
    translator, _ = states_translator(tokenizer)
    agent = NavigationAgent(AgentConfig(**TINY), len(tokenizer), 136, translator)
    clipped = {id(p) for p in clipped_parameters(agent)}
    names = {n for n, p in agent.named_parameters() if id(p) in clipped}
    rest = {n for n, _ in agent.named_parameters()} - names
    assert any(n.startswith("vln_bert.") for n in names) and "action_state_project.0.weight" in names
    assert rest and all(n.split(".")[0] in ("critic", "translator", "split_head") for n in rest)
    assert any(n.startswith("critic.") for n in rest) and any(n.startswith("split_head.") for n in rest)
    for p in agent.parameters():
        p.grad = torch.full_like(p, 10.0)
    torch.nn.utils.clip_grad_norm_(clipped_parameters(agent), 1.0)
    critic_grad = agent.critic.state2value[0].weight.grad
    assert torch.equal(critic_grad, torch.full_like(critic_grad, 10.0))  # untouched
    norm = torch.linalg.vector_norm(torch.stack([p.grad.norm() for p in clipped_parameters(agent)]))
    assert norm == pytest.approx(1.0, rel=1e-4)


def test_learning_rate_schedule():
    from syfis.agent.train import learning_rate

    constant = AgentConfig(**{**TINY, "lr": 1e-3, "iters": 300})
    assert [learning_rate(constant, i) for i in (0, 150, 299)] == [1e-3, 1e-3, 1e-3]
    linear = constant.override(lr_schedule="linear")
    got = [learning_rate(linear, i) for i in (0, 150, 299)]
    assert got == pytest.approx([1e-3, 5e-4, 1e-3 / 300])
    with pytest.raises(ValueError, match="lr_schedule"):
        AgentConfig(lr_schedule="cosine")


def test_pretrained_translator_computes_inside_the_agent_what_it_computes_alone(tmp_path):
    """The recipe end to end on fixed inputs: a translator pre-trained on a baseline agent's frozen
    language branch, loaded into an agent initialised from that baseline, gives the same X~, X~' and SIG
    logits at every word position as the translator alone on the same instruction and views (eval mode,
    no dropout). A different input layout (e.g. the LSTM not reading [CLS] first, as in pre-training) or
    weights left fresh or overwritten would break the equality."""
    from syfis.agent.checkpoint import load_pretrained_weights, save_checkpoint
    from syfis.text.encoder import load_text_encoder

    tokenizer = WordTokenizer.build(["walk forward past the sofa . turn right and stop at the lamp"])
    config = AgentConfig(**TINY)
    torch.manual_seed(3)
    baseline = NavigationAgent(config.override(use_translator=False), len(tokenizer), 136)
    base_ckpt = save_checkpoint(tmp_path / "base.pt", model=baseline, optimizer=None, tokenizer=tokenizer,
                                iteration=1, features={"dim": 8, "file_dim": 8, "path": "tiny.h5"},
                                translator=None)
    encoder, enc_tokenizer, enc_info = load_text_encoder(base_ckpt)
    translator = Translator(TranslatorConfig(hidden=32, embed=16),
                            TranslatorShape(len(enc_tokenizer), feature_dim=8, text_dim=32))
    translator.attach_text_encoder(encoder, tokenizer.pad_id, tokenizer.cls_id, tokenizer.sep_id)
    tr_ckpt = save_translator(tmp_path / "translator.pt", model=translator, optimizer=None,
                              vocab=TextCodec(enc_tokenizer), step=5,
                              features={"dim": 8, "file_dim": 8, "path": "tiny.h5"}, text_encoder=enc_info)
    alone = translator.eval()

    loaded, _, agent_tokenizer = load_pretrained_translator(tr_ckpt)
    agent = NavigationAgent(config, len(agent_tokenizer), 136, loaded)
    load_pretrained_weights(agent, base_ckpt, agent_tokenizer, strict=True, report=lambda line: None)
    agent.eval()

    enc = tokenizer.encode(["walk", "forward", "past", "the", "sofa", ".", "turn", "right"], 20)
    ids = torch.tensor([enc.ids])
    mask = torch.ones_like(ids, dtype=torch.bool)
    gen = torch.Generator().manual_seed(0)
    views = torch.randn(1, 3, 136, generator=gen)  # 3 candidate views, then STOP (zeros)
    cand = torch.cat([views, torch.zeros(1, 1, 136)], dim=1)
    cand_mask = torch.ones(1, 4, dtype=torch.bool)

    with torch.no_grad():
        text_alone = alone.encode_text(ids)  # [CLS] w1..wn [SEP], as in pre-training
        attended_alone = alone.attend(text_alone, mask, views, torch.ones(1, 3, dtype=torch.bool))
        logits_alone = alone.generate_logits(attended_alone, text_alone)

        state, ctx = agent.encode_language(ids, mask)
        out = agent.step(state, ctx, torch.zeros(1, 128), cand, cand_mask)
        logits_agent = agent.translator.generate_logits(out.translated, out.translator_text)
    # the agent's positions are X's: w1..wn [SEP] (its [CLS] is the state), the translator's 1..n+1
    torch.testing.assert_close(out.translator_text, text_alone[:, 1:], rtol=0, atol=1e-6)
    torch.testing.assert_close(out.translated, attended_alone[:, 1:], rtol=0, atol=1e-6)
    torch.testing.assert_close(logits_agent, logits_alone[:, 1:], rtol=0, atol=1e-5)
