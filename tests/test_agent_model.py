"""Recurrent VLN-BERT: public checkpoint names and loading, tokenizers, the translator in the loop."""

from __future__ import annotations

import pytest
import torch

from syfis.agent.checkpoint import load_pretrained_weights
from syfis.agent.config import PRESETS, AgentConfig
from syfis.agent.model import NavigationAgent
from syfis.agent.tokenizer import WordPieceTokenizer, WordTokenizer
from syfis.errors import DataError
from syfis.translator.config import TranslatorConfig
from syfis.translator.model import Translator, TranslatorShape

torch.set_num_threads(1)
TINY = AgentConfig(hidden=32, heads=4, intermediate=64, la_layers=2, vl_layers=2, max_positions=64)
FEAT = 8 + 128


def test_paper_size_parameter_names_and_shapes():
    """The names/shapes of Recurrent-VLN-BERT (PREVALENT init, 2048 + 128 features, BERT-base vocabulary)."""
    agent = NavigationAgent(PRESETS["paper"], vocab_size=30522, feature_dim=2176)
    shapes = {k: tuple(v.shape) for k, v in agent.state_dict().items()}
    expected = {
        "vln_bert.embeddings.word_embeddings.weight": (30522, 768),
        "vln_bert.embeddings.position_embeddings.weight": (512, 768),
        "vln_bert.embeddings.token_type_embeddings.weight": (2, 768),
        "vln_bert.embeddings.LayerNorm.weight": (768,),
        "vln_bert.lalayer.8.attention.self.query.weight": (768, 768),
        "vln_bert.lalayer.8.attention.output.LayerNorm.bias": (768,),
        "vln_bert.lalayer.0.intermediate.dense.weight": (3072, 768),
        "vln_bert.lalayer.0.output.dense.weight": (768, 3072),
        "vln_bert.addlayer.3.visual_attention.att.key.weight": (768, 768),
        "vln_bert.addlayer.3.visual_attention.output.dense.weight": (768, 768),
        "vln_bert.addlayer.0.visn_self_att.self.value.bias": (768,),
        "vln_bert.addlayer.0.visn_inter.dense.weight": (3072, 768),
        "vln_bert.addlayer.0.visn_output.LayerNorm.weight": (768,),
        "vln_bert.vision_encoder.visn_fc.weight": (768, 2176),
        "vln_bert.vision_encoder.visn_layer_norm.weight": (768,),
        "vln_bert.pooler.dense.weight": (768, 768),
        "action_state_project.0.weight": (768, 768 + 128),
        "action_LayerNorm.weight": (768,),
        "vis_lang_LayerNorm.bias": (768,),
        "state_proj.weight": (768, 1536),
        "state_LayerNorm.weight": (768,),
        "critic.state2value.0.weight": (512, 768),
        "critic.state2value.3.weight": (1, 512),
    }
    for key, shape in expected.items():
        assert shapes.get(key) == shape, key
    assert sum(1 for k in shapes if k.startswith("vln_bert.lalayer.") and k.endswith("query.weight")) == 9
    assert (
        sum(1 for k in shapes if k.startswith("vln_bert.addlayer.") and k.endswith("att.query.weight")) == 4
    )


def _batch(agent: NavigationAgent, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    ids = torch.randint(4, agent.vocab_size, (2, 7), generator=g)
    mask = torch.ones(2, 7, dtype=torch.bool)
    mask[1, 5:] = False
    cand = torch.randn(2, 4, FEAT, generator=g)
    cmask = torch.tensor([[True, True, True, True], [True, True, False, False]])
    return ids, mask, cand, cmask


def test_step_shapes_and_masking():
    agent = NavigationAgent(TINY, vocab_size=20, feature_dim=FEAT).eval()
    ids, mask, cand, cmask = _batch(agent)
    state, ctx = agent.encode_language(ids, mask)
    assert state.shape == (2, 32) and ctx.tokens.shape == (2, 6, 32)
    out = agent.step(state, ctx, torch.zeros(2, 128), cand, cmask)
    assert out.state.shape == (2, 32) and out.logits.shape == (2, 4)
    assert torch.isinf(out.logits[1, 2:]).all() and torch.isfinite(out.logits[0]).all()
    # padded text does not change the result
    ids2 = ids.clone()
    ids2[1, 5:] = 3
    s2, c2 = agent.encode_language(ids2, mask)
    out2 = agent.step(s2, c2, torch.zeros(2, 128), cand, cmask)
    torch.testing.assert_close(out.logits[1], out2.logits[1])


def test_load_prevalent_style_weights(tmp_path):
    tokenizer = WordPieceTokenizer(["[PAD]", "[UNK]", "[CLS]", "[SEP]"] + [f"w{i}" for i in range(16)])
    source = NavigationAgent(TINY, vocab_size=len(tokenizer), feature_dim=FEAT)
    # PREVALENT's file: backbone under "bert.", plus pre-training heads the agent does not have
    state = {
        "bert." + k[len("vln_bert.") :]: v
        for k, v in source.state_dict().items()
        if k.startswith("vln_bert.")
    }
    state["cls.predictions.bias"] = torch.zeros(len(tokenizer))
    path = tmp_path / "pytorch_model.bin"
    torch.save(state, path)
    agent = NavigationAgent(TINY, vocab_size=len(tokenizer), feature_dim=FEAT)
    fresh, ignored = load_pretrained_weights(agent, path, tokenizer)
    assert ignored == ["cls.predictions.bias"]
    assert "state_proj.weight" in fresh and not any(k.startswith("vln_bert.") for k in fresh)
    torch.testing.assert_close(
        agent.vln_bert.lalayer[1].attention.self.query.weight,
        source.vln_bert.lalayer[1].attention.self.query.weight,
    )
    # a feature size that does not match names the tensor
    other = NavigationAgent(TINY, vocab_size=len(tokenizer), feature_dim=FEAT + 4)
    with pytest.raises(DataError, match=r"vision_encoder\.visn_fc\.weight.*shape \(32, 136\).*\(32, 140\)"):
        load_pretrained_weights(other, path, tokenizer)
    # a vocabulary that does not match the weights
    small_vocab = WordPieceTokenizer(["[PAD]", "[UNK]", "[CLS]", "[SEP]", "w0"])
    agent_small = NavigationAgent(TINY, vocab_size=len(small_vocab), feature_dim=FEAT)
    with pytest.raises(DataError, match="20 token embeddings but the vocabulary has 5 tokens"):
        load_pretrained_weights(agent_small, path, small_vocab)


def test_wordpiece_tokenizer(tmp_path):
    vocab = tmp_path / "vocab.txt"
    vocab.write_text(
        "\n".join(["[PAD]", "[UNK]", "[CLS]", "[SEP]", "walk", "##ing", "stair", "##s", "the", ".", "cafe"])
        + "\n"
    )
    tok = WordPieceTokenizer.from_file(vocab)
    enc = tok.encode(["walking", "the", "stairs", "xyz", "café", "."], max_len=32)
    assert enc.ids == [2, 4, 5, 8, 6, 7, 1, 10, 9, 3]
    assert enc.word_index == [-1, 0, 0, 1, 2, 2, 3, 4, 5, -1]
    assert enc.last_piece == [False, False, True, True, False, True, True, True, True, False]
    # truncation keeps whole words and always ends with [SEP]
    assert tok.encode(["walking", "the"], max_len=4).ids == [2, 4, 5, 3]
    (tmp_path / "bad.txt").write_text("a\nb\n")
    with pytest.raises(DataError, match=r"lacks \[PAD\], \[UNK\], \[CLS\], \[SEP\]"):
        WordPieceTokenizer.from_file(tmp_path / "bad.txt")


def test_word_tokenizer_uses_bos_eos_as_cls_sep():
    tok = WordTokenizer.build(["walk to the door", "walk"])
    enc = tok.encode(["walk", "to", "nowhere"], max_len=10)
    assert enc.ids[0] == 2 and enc.ids[-1] == 3
    assert tok.tokens[enc.ids[1]] == "walk" and enc.ids[3] == 1  # unknown word


def _translator(hidden: int = 32) -> Translator:
    return Translator(
        TranslatorConfig(hidden=hidden, embed=16), TranslatorShape(vocab_size=20, feature_dim=8)
    )


def test_translator_is_in_the_loop():
    torch.manual_seed(0)
    agent = NavigationAgent(TINY, vocab_size=20, feature_dim=FEAT, translator=_translator()).eval()
    ids, mask, cand, cmask = _batch(agent)
    state, ctx = agent.encode_language(ids, mask)
    out = agent.step(state, ctx, torch.zeros(2, 128), cand, cmask)
    # X~' is the translator's attention of the agent's own text states over the candidates
    # (only the real candidate views: the last valid entry of a row is STOP)
    views = torch.tensor([[True, True, True, False], [True, False, False, False]])
    expected = agent.translator.attend(ctx.tokens, ctx.mask, cand, views)
    torch.testing.assert_close(out.translated, expected)
    assert not torch.allclose(out.translated, agent.translator.attend(ctx.tokens, ctx.mask, cand, cmask))
    with torch.no_grad():
        for p in agent.translator.view_lstm.parameters():
            p.add_(0.3)
    changed = agent.step(state, ctx, torch.zeros(2, 128), cand, cmask)
    assert not torch.allclose(changed.translated, out.translated)
    assert not torch.allclose(changed.logits[0], out.logits[0])  # the agent's decision reads X~' and X''
    assert not torch.allclose(changed.state, out.state)
    # a translator of another hidden size is bridged by projections
    bridged = NavigationAgent(TINY, vocab_size=20, feature_dim=FEAT, translator=_translator(16)).eval()
    s, c = bridged.encode_language(ids, mask)
    assert bridged.step(s, c, torch.zeros(2, 128), cand, cmask).translated.shape == (2, 6, 16)
    with pytest.raises(ValueError, match="translator reads 136-dimensional candidate views"):
        NavigationAgent(TINY, vocab_size=20, feature_dim=FEAT + 1, translator=_translator())


def test_checkpoint_round_trip_and_mismatches(tmp_path):
    from syfis.agent.checkpoint import build_agent, load_checkpoint, save_checkpoint

    tok = WordTokenizer.build(["walk to the door"])
    agent = NavigationAgent(TINY, vocab_size=len(tok), feature_dim=FEAT)
    path = save_checkpoint(
        tmp_path / "a.pt",
        model=agent,
        optimizer=None,
        tokenizer=tok,
        iteration=3,
        features={"dim": 8, "file_dim": 8, "path": "f.h5"},
        translator=None,
    )
    ckpt = load_checkpoint(path)
    rebuilt, tok2, info = build_agent(ckpt)
    assert info is None and tok2.tokens == tok.tokens
    for key, value in agent.state_dict().items():
        assert torch.equal(rebuilt.state_dict()[key], value), key
    # a config that does not match the weights names the first tensor that differs
    bad = dict(ckpt, config={**ckpt["config"], "intermediate": 48})
    with pytest.raises(DataError, match=r"lalayer\.0\.intermediate\.dense\.weight.*\(64, 32\).*\(48, 32\)"):
        build_agent(bad, "a.pt")
    # a vocabulary that is not the one the weights were trained with
    other = dict(ckpt, tokenizer={**ckpt["tokenizer"], "tokens": ckpt["tokenizer"]["tokens"] + ["extra"]})
    with pytest.raises(DataError, match="vocabulary does not match its recorded digest"):
        build_agent(other, "a.pt")
    resized = WordTokenizer.build(["walk to the door", "and the window"])
    other = dict(ckpt, tokenizer=resized.to_dict())
    with pytest.raises(DataError, match=r"word_embeddings\.weight"):
        build_agent(other, "a.pt")
    with pytest.raises(DataError, match="not a syfis agent checkpoint"):
        torch.save({"format": "other"}, tmp_path / "b.pt")
        load_checkpoint(tmp_path / "b.pt")
