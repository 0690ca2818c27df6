"""Recurrent VLN-BERT: public checkpoint names and loading, tokenizers, the translator in the loop."""

from __future__ import annotations

import pytest
import torch

from syfis.agent.checkpoint import load_pretrained_weights
from syfis.agent.config import PRESETS, AgentConfig
from syfis.agent.model import NavigationAgent
from syfis.errors import DataError
from syfis.text.bert import extended_mask
from syfis.text.tokenizer import WordPieceTokenizer, WordTokenizer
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


def _translator(hidden: int = 32, text_dim: int | None = 32) -> Translator:
    """A translator that reads 32-dimensional token states (the agent's X), as pre-trained with
    ``--text-encoder``."""
    return Translator(
        TranslatorConfig(hidden=hidden, embed=16),
        TranslatorShape(vocab_size=20, feature_dim=8, text_dim=text_dim),
    )


def test_translator_is_in_the_loop():
    torch.manual_seed(0)
    agent = NavigationAgent(TINY, vocab_size=20, feature_dim=FEAT, translator=_translator()).eval()
    ids, mask, cand, cmask = _batch(agent)
    state, ctx = agent.encode_language(ids, mask)
    out = agent.step(state, ctx, torch.zeros(2, 128), cand, cmask)
    # X~ is the translator's text LSTM over the agent's own token states [CLS] X (the layout of its
    # pre-training), kept at X's positions; X~' its attention over the candidates (only the real
    # candidate views: the last valid entry of a row is STOP)
    x = agent.vln_bert.embeddings(ids)
    for layer in agent.vln_bert.lalayer:
        x = layer(x, extended_mask(mask, x.dtype))
    torch.testing.assert_close(ctx.tokens, x[:, 1:])
    torch.testing.assert_close(ctx.translator_text, agent.translator.read_states(x)[:, 1:])
    assert not torch.allclose(ctx.translator_text, agent.translator.read_states(ctx.tokens))
    views = torch.tensor([[True, True, True, False], [True, False, False, False]])
    expected = agent.translator.attend(ctx.translator_text, ctx.mask, cand, views)
    torch.testing.assert_close(out.translated, expected)
    assert not torch.allclose(
        out.translated, agent.translator.attend(ctx.translator_text, ctx.mask, cand, cmask)
    )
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
    # a translator of its own word vocabulary cannot read the instruction: refused
    with pytest.raises(ValueError, match="--text-encoder"):
        NavigationAgent(TINY, vocab_size=20, feature_dim=FEAT, translator=_translator(text_dim=None))


def test_x_double_prime_is_the_split_head_scalar_times_x():
    """Paper §3.4: X_m' = sigmoid(MLP(X~')) is one scalar per token, X'' = X_m' ⊙ X, and SS trains that
    very head: its gradient reaches the head and the head's output changes the action logits."""
    import torch.nn.functional as F

    torch.manual_seed(0)
    # the paper's head (X~' alone); the default also reads the state (tests/test_agent_split_stats.py)
    agent = NavigationAgent(TINY.override(split_reads_state=False), vocab_size=20, feature_dim=FEAT,
                            translator=_translator()).eval()
    assert not hasattr(agent, "translation_gate")
    ids, mask, cand, cmask = _batch(agent)
    state, ctx = agent.encode_language(ids, mask)
    out = agent.step(state, ctx, torch.zeros(2, 128), cand, cmask)
    assert out.split_logits.shape == (2, 6)
    probs = torch.sigmoid(out.split_logits)
    assert ((probs > 0) & (probs < 1)).all()
    torch.testing.assert_close(out.split_logits, agent.split_head(out.translated).squeeze(-1))
    # SS (BCE against a 0/1 span) sends gradient into the split head
    span = torch.zeros(2, 6)
    span[:, 1:3] = 1.0
    ss = F.binary_cross_entropy_with_logits(out.split_logits, span)
    grads = torch.autograd.grad(ss, list(agent.split_head.parameters()))
    assert all(float(g.abs().sum()) > 0 for g in grads)
    # the X'' block of the text input is exactly X_m' * X: swap in a head whose output is known
    with torch.no_grad():
        last = agent.split_head[2]
        last.weight.zero_()
        last.bias.fill_(20.0)  # X_m' ~ 1: X'' = X
        ones = agent.step(state, ctx, torch.zeros(2, 128), cand, cmask)
        last.bias.fill_(-20.0)  # X_m' ~ 0: X'' = 0
        zeros = agent.step(state, ctx, torch.zeros(2, 128), cand, cmask)
    assert not torch.allclose(ones.logits[0], zeros.logits[0])  # the head's output reaches the policy
    assert not torch.allclose(ones.logits[0], out.logits[0])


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


def test_tf_layernorm_names_are_mapped_fresh_tensors_reported_and_strict_fails(tmp_path):
    tokenizer = WordPieceTokenizer(["[PAD]", "[UNK]", "[CLS]", "[SEP]"] + [f"w{i}" for i in range(16)])
    torch.manual_seed(3)
    source = NavigationAgent(TINY, vocab_size=len(tokenizer), feature_dim=FEAT)
    with torch.no_grad():  # LayerNorms away from their initialisation (weight 1, bias 0)
        for name, p in source.named_parameters():
            if ".LayerNorm." in name:
                p.add_(torch.rand_like(p) + 0.5)
    state = {}
    for k, v in source.state_dict().items():
        if not k.startswith("vln_bert."):
            continue
        k = "bert." + k[len("vln_bert.") :]
        # TF-converted BERT: LayerNorm.gamma / LayerNorm.beta
        k = k.replace(".LayerNorm.weight", ".LayerNorm.gamma").replace(".LayerNorm.bias", ".LayerNorm.beta")
        state[k] = v
    assert any(k.endswith("LayerNorm.gamma") for k in state)
    path = tmp_path / "tf.bin"
    torch.save(state, path)
    agent = NavigationAgent(TINY, vocab_size=len(tokenizer), feature_dim=FEAT)
    lines: list[str] = []
    fresh, ignored = load_pretrained_weights(agent, path, tokenizer, report=lines.append)
    assert ignored == [] and not any(k.startswith("vln_bert.") for k in fresh)
    ln = agent.vln_bert.lalayer[0].attention.output.LayerNorm
    torch.testing.assert_close(ln.weight, source.vln_bert.lalayer[0].attention.output.LayerNorm.weight)
    assert not torch.equal(ln.weight, torch.ones_like(ln.weight))  # not left at its initialisation
    # every tensor left fresh is reported, one line each
    assert sorted(lines) == sorted(f"tf.bin: {k} left at its initialisation" for k in fresh)
    assert "tf.bin: state_proj.weight left at its initialisation" in lines
    # a backbone tensor missing from the file: reported, and fatal with strict
    del state["bert.lalayer.1.output.dense.weight"]
    torch.save(state, path)
    lines.clear()
    load_pretrained_weights(NavigationAgent(TINY, len(tokenizer), FEAT), path, tokenizer, report=lines.append)
    assert "tf.bin: vln_bert.lalayer.1.output.dense.weight left at its initialisation" in lines
    with pytest.raises(DataError, match=r"vln_bert\.lalayer\.1\.output\.dense\.weight.*1 backbone tensor"):
        load_pretrained_weights(NavigationAgent(TINY, len(tokenizer), FEAT), path, tokenizer, strict=True,
                                report=lines.append)


def test_step_shortcuts_compute_what_the_plain_formulas_do():
    """The step's savings are exact: X'' = X_m' ⊙ X projected as m ⊙ (X W) + b, the split head's state
    half computed once per row, the translator's text half of its attention once per episode."""
    from syfis.agent.model import StepText

    torch.manual_seed(0)
    linear = torch.nn.Linear(32, 32)
    x, xt, gate = torch.randn(2, 5, 32), torch.randn(2, 5, 32), torch.rand(2, 5)
    text = StepText(x, xt, gate)
    plain = torch.cat([x, xt, gate[..., None] * x], dim=1)
    torch.testing.assert_close(text.states(), plain)
    torch.testing.assert_close(text.project(linear), linear(plain))

    agent = NavigationAgent(TINY, vocab_size=20, feature_dim=FEAT, translator=_translator()).eval()
    ids, mask, cand, cmask = _batch(agent)
    state, ctx = agent.encode_language(ids, mask)
    angle = torch.randn(2, 128)
    out = agent.step(state, ctx, angle, cand, cmask)
    state_in = agent.action_LayerNorm(agent.action_state_project(torch.cat([state, angle], dim=-1)))
    views = torch.tensor([[True, True, True, False], [True, False, False, False]])
    tr = agent.translator
    text_states = ctx.translator_text
    weights = torch.einsum("blh,bch->blc", tr.attention(text_states), tr.encode_views(cand))
    weights = weights.masked_fill(~views[:, None, :], torch.finfo(weights.dtype).min).softmax(dim=-1)
    context = torch.einsum("blc,bch->blh", weights, tr.encode_views(cand))
    translated = torch.tanh(tr.attention_out(torch.cat([context, text_states], dim=-1)))
    translated = translated * ctx.mask[..., None]
    torch.testing.assert_close(out.translated, translated)
    split_in = torch.cat([translated, state_in[:, None, :].expand(-1, translated.shape[1], -1)], dim=-1)
    torch.testing.assert_close(out.split_logits, agent.split_head(split_in).squeeze(-1))
