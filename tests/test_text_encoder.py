"""One text representation in both phases: the translator pre-trained on the agent's token states."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from conftest import run_cli
from test_translator_toy import make_toy_dataset

from syfis.agent.checkpoint import save_checkpoint as save_agent
from syfis.agent.config import AgentConfig
from syfis.agent.model import NavigationAgent
from syfis.errors import DataError
from syfis.text.encoder import TextCodec, load_text_encoder, unknown_rate
from syfis.text.tokenizer import WordTokenizer
from syfis.translator.checkpoint import load_checkpoint, load_translator
from syfis.translator.config import load_config
from syfis.translator.data import Collate, Example
from syfis.translator.train import train

torch.set_num_threads(1)
AGENT = AgentConfig(hidden=16, heads=2, intermediate=32, la_layers=1, vl_layers=1, max_positions=64)
TINY = {"hidden": 16, "embed": 8, "steps": 4, "batch_size": 4, "eval_every": 0, "checkpoint_every": 0,
        "log_every": 2, "eval_max_examples": 16, "generator_input": "attended"}


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    root = tmp_path_factory.mktemp("toy_states")
    data, feats = make_toy_dataset(root)
    from syfis.translator.data import read_rows, texts_of

    tokenizer = WordTokenizer.build(texts_of(read_rows(data, "train")))
    torch.manual_seed(0)
    agent = NavigationAgent(AGENT, len(tokenizer), 8 + AGENT.angle_dim).eval()
    ckpt = save_agent(root / "agent.pt", model=agent, optimizer=None, tokenizer=tokenizer, iteration=0,
                      features={"dim": 8, "file_dim": 8, "path": str(feats)}, translator=None)
    return data, feats, ckpt, agent, tokenizer


def test_text_encoder_is_the_agents_language_branch(toy, tmp_path):
    _, _, ckpt, agent, tokenizer = toy
    encoder, tok, info = load_text_encoder(ckpt)
    assert tok.digest() == tokenizer.digest() and info["config"]["hidden"] == 16
    enc = tokenizer.encode(["walk", "past", "the", "sofa"], 80)
    ids = torch.tensor([enc.ids])
    _, ctx = agent.encode_language(ids, torch.ones_like(ids, dtype=torch.bool))
    torch.testing.assert_close(encoder(ids)[:, 1:], ctx.tokens)  # exactly the agent's X
    assert not any(p.requires_grad for p in encoder.parameters())
    encoder.train()
    assert not encoder.training  # frozen: never in training mode (no dropout)
    # a checkpoint that lacks part of the language branch is refused, naming the tensor
    raw = torch.load(ckpt, weights_only=False)
    del raw["model"]["vln_bert.lalayer.0.output.dense.weight"]
    torch.save(raw, tmp_path / "partial.pt")
    with pytest.raises(DataError, match=r"vln_bert\.lalayer\.0\.output\.dense\.weight.*missing"):
        load_text_encoder(tmp_path / "partial.pt")


def test_unknown_rate_is_hand_computable():
    tok = WordTokenizer.build(["walk past the sofa"])
    # "walk past the zebra ." -> 5 words, "zebra" and "." unknown
    assert unknown_rate(TextCodec(tok), ["walk past the zebra ."]) == (2, 5)


def test_states_mode_pretraining_checkpoint_eval_and_unknown_rate(toy, tmp_path):
    data, feats, ckpt, _, tokenizer = toy
    path = train(data, feats, tmp_path / "run", config=load_config("small", **TINY), text_encoder=ckpt,
                 curve=False)
    saved = load_checkpoint(path)
    assert saved["text_encoder"]["tokenizer"]["digest"] == tokenizer.digest()
    assert saved["vocab"] == tokenizer.tokens  # the generation head spells the agent's tokens
    model, vocab, _ = load_translator(path)
    assert model.reads_states and model.text_encoder is not None
    # the frozen encoder was not trained: its tensors are the agent's
    agent_state = torch.load(ckpt, weights_only=False)["model"]
    for key, value in saved["model"].items():
        if key.startswith("text_encoder."):
            assert torch.equal(value, agent_state["vln_bert." + key[len("text_encoder."):]]), key
    log = [json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    data_rec = log[0]["data"]
    assert data_rec["text_input"] == "states" and data_rec["sig_steps"] > 0
    assert data_rec["dsl_steps"] == data_rec["sig_steps"] - data_rec["fallback_steps"]
    # eval-translator prints the share of instruction words it cannot represent
    known = " ".join(w for w in tokenizer.tokens[4:7])
    r2r = tmp_path / "R2R_val_unseen.json"
    r2r.write_text(json.dumps([{"scan": "s", "path_id": 1, "path": ["a", "b"], "heading": 0.0,
                                "instructions": [f"{known} qwertyuiop"]}]))
    res = run_cli("eval-translator", path, "--data", data, "--split", "val_unseen", "--instructions", r2r,
                  "--json", tmp_path / "m.json")
    assert res.exit_code == 0, res.output
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert metrics["unknown_rate"] == pytest.approx(1 / 4) and metrics["instruction_words"] == 4
    assert "unknown to the translator: 25.00 %" in res.output


def test_fallback_rows_serve_sig_but_stay_out_of_dsl_by_default():
    def example(fallback: bool) -> dict:
        ex = Example(name="t/0", key="s_v", agent_view=0, views=[0, 1], positive=[5, 6], anchor=[5],
                     negatives=[[7], [8]], negative_kinds=["hard", "easy"], verb=[5], landmark=[6],
                     fallback=fallback)
        return {"example": ex, "views": np.zeros((2, 4), dtype=np.float32)}

    items = [example(False), example(True)]
    default = Collate()(items)
    assert default["negative_mask"].tolist() == [[True, True], [False, False]]
    assert default["targets"].tolist()[1][:3] == [5, 6, 3]  # the fallback positive is still a SIG target
    kept = Collate(dsl_fallback=True)(items)
    assert kept["negative_mask"].tolist() == [[True, True], [True, True]]
    closed = Collate(pad=0, bos=2, eos=3, close_text=True)(items)
    assert closed["tokens"][0].tolist()[:4] == [2, 5, 6, 3]  # [CLS] positive [SEP], as the agent encodes


def test_r2r_val_unseen_words_the_agent_vocabulary_cannot_spell(shared_data):
    """With the agent's word vocabulary of R2R train, ≤ 1 % of val_unseen instruction words are unknown
    (the translator's own SyFiS vocabulary left ~24 % of train words unknown)."""
    from syfis.world.episodes import read_episodes

    def texts(split: str) -> list[str]:
        return [t for ep in read_episodes(shared_data / "r2r" / f"R2R_{split}.json") for t in ep.instructions]

    train_texts, val_texts = texts("train"), texts("val_unseen")
    tok = WordTokenizer.build(train_texts)
    unknown, total = unknown_rate(TextCodec(tok), val_texts)
    assert total > 30000
    assert unknown / total <= 0.01, f"{unknown} of {total} words unknown"
