"""SIG / DSL losses against hand-computed values; masking of padding and missing negatives; the model."""

from __future__ import annotations

import math

import pytest
import torch

from syfis.text.vocab import BOS_ID, EOS_ID, PAD_ID, UNK_ID, Vocab, instruction_words
from syfis.translator.config import TranslatorConfig
from syfis.translator.losses import dsl_loss, masked_mean, sig_loss
from syfis.translator.model import Translator, TranslatorShape


def test_sig_loss_ignores_padding():
    logits = torch.zeros(1, 3, 4)
    logits[0, 1, 3] = math.log(3.0)  # p(3) = 3 / (1 + 1 + 1 + 3) = 0.5
    logits[0, 2] = torch.tensor([100.0, -100.0, 7.0, 3.0])  # a padded target: must not count
    targets = torch.tensor([[2, 3, PAD_ID]])
    expected = (math.log(4.0) + math.log(2.0)) / 2
    assert sig_loss(logits, targets).item() == pytest.approx(expected, rel=1e-6)


def test_masked_mean_uses_valid_tokens_only():
    states = torch.tensor([[[1.0, 2.0], [3.0, 4.0], [100.0, 100.0]]])
    mask = torch.tensor([[True, True, False]])
    assert masked_mean(states, mask).tolist() == [[2.0, 3.0]]
    assert masked_mean(states, torch.zeros(1, 3, dtype=torch.bool)).tolist() == [[0.0, 0.0]]


def test_dsl_loss_hand_computed_with_missing_negatives_masked():
    anchor = torch.tensor([[0.0, 0.0], [1.0, 1.0]])
    positive = torch.tensor([[3.0, 4.0], [1.0, 1.0]])  # D = 5 and 0
    negatives = torch.tensor([[[0.0, 1.0], [6.0, 8.0]],  # D = 1 -> hinge 5 - 1 + 1 = 5; D = 10 -> 0
                              [[1.0, 1.5], [1e3, 1e3]]])  # D = 0.5 -> hinge 0.5; the second is padding
    mask = torch.tensor([[True, True], [True, False]])
    loss = dsl_loss(anchor, positive, negatives, mask, margin=1.0)
    assert loss.item() == pytest.approx((5.0 + 0.0 + 0.5) / 3, abs=1e-5)
    # margin enters linearly for active triples
    assert dsl_loss(anchor, positive, negatives, mask, margin=0.5).item() == pytest.approx(
        (4.5 + 0.0 + 0.0) / 3, abs=1e-5)
    # a step without real negatives contributes nothing; a batch without any gives 0
    none = torch.zeros(2, 2, dtype=torch.bool)
    assert dsl_loss(anchor, positive, negatives, none).item() == 0.0


def test_dsl_gradient_never_reaches_padded_negatives():
    negatives = torch.tensor([[[0.0, 1.0], [0.0, 0.5]]], requires_grad=True)
    loss = dsl_loss(torch.zeros(1, 2), torch.tensor([[3.0, 4.0]]), negatives, torch.tensor([[True, False]]))
    loss.backward()
    assert negatives.grad[0, 1].abs().sum().item() == 0.0
    assert negatives.grad[0, 0].abs().sum().item() > 0.0


def test_vocab_is_deterministic_and_encodes_unknown_words():
    vocab = Vocab.build(["turn left to sofa", "walk to the sofa", "Turn LEFT."])
    assert vocab.tokens[:4] == ["<pad>", "<unk>", "<bos>", "<eos>"]
    assert vocab.tokens[4:8] == ["left", "sofa", "to", "turn"]  # by count, then alphabetical
    assert vocab.encode_words("turn to piano") == [vocab.index["turn"], vocab.index["to"], UNK_ID]
    assert instruction_words("Walk past the bed-frame.") == ["walk", "past", "the", "bed", "-", "frame", "."]
    assert Vocab.build(["b a", "a"]).digest() == Vocab.build(["a", "a b"]).digest()
    assert {BOS_ID, EOS_ID, PAD_ID} == {2, 3, 0}


def _tiny_model(**kw) -> Translator:
    torch.manual_seed(0)
    cfg = TranslatorConfig(hidden=8, embed=6, dropout=0.0, **kw)
    return Translator(cfg, TranslatorShape(vocab_size=10, feature_dim=5)).eval()


def test_attention_ignores_padded_candidates_and_padded_tokens():
    model = _tiny_model()
    tokens = torch.tensor([[2, 5, 6, 0, 0]])
    feats = torch.randn(1, 4, 5 + 128)
    cand_mask = torch.tensor([[True, True, True, False]])
    text = model.encode_text(tokens)
    out = model.attend(text, tokens != 0, feats, cand_mask)
    feats2 = feats.clone()
    feats2[0, 3] = 50.0  # change the padded candidate only
    tokens2 = tokens.clone()
    tokens2[0, 3:] = 7  # and what follows the valid tokens
    out2 = model.attend(model.encode_text(tokens2), tokens != 0, feats2, cand_mask)
    torch.testing.assert_close(out[0, :3], out2[0, :3], rtol=0, atol=0)
    assert out[0, 3:].abs().sum() == 0  # padded tokens give zeros
    assert model.generate_logits(out).shape == (1, 5, 10)


def test_attention_is_the_speakers_soft_dot_attention_on_a_hand_computed_case():
    # H = 2, W = I, one token x~ = (1, 0), two views e1, e2: scores (1, 0), weights (e, 1) / (e + 1),
    # ctx = (0.731059, 0.268941); W_o = [[1, 0, 0, 1], [0, 1, -1, 0]] on [ctx; x~] gives
    # (0.731059 + 0, 0.268941 - 1) and X~' = tanh of it = (0.623713, -0.623713)
    model = Translator(TranslatorConfig(hidden=2, embed=2, dropout=0.0),
                       TranslatorShape(vocab_size=10, feature_dim=5)).eval()
    with torch.no_grad():
        model.attention.weight.copy_(torch.eye(2))
        model.attention_out.weight.copy_(torch.tensor([[1.0, 0.0, 0.0, 1.0], [0.0, 1.0, -1.0, 0.0]]))
    text = torch.tensor([[[1.0, 0.0]]])
    views = torch.tensor([[[1.0, 0.0], [0.0, 1.0], [9.0, 9.0]]])  # the third view is padding
    out, weights = model.attend_states(text, views, torch.tensor([[True, True, False]]))
    torch.testing.assert_close(weights, torch.tensor([[[0.731059, 0.268941, 0.0]]]), atol=1e-6, rtol=0)
    torch.testing.assert_close(out, torch.tensor([[[0.623713, -0.623713]]]), atol=1e-6, rtol=0)
    # the same context with another text state gives another X~': the text state is in X~'
    out2, _ = model.attend_states(torch.tensor([[[1.0, 0.5]]]), views, torch.tensor([[True, True, False]]))
    assert not torch.allclose(out2, out)


def test_literal_attention_and_old_configs_keep_the_bare_context():
    model = Translator(TranslatorConfig(hidden=2, embed=2, dropout=0.0, speaker_attention=False),
                       TranslatorShape(vocab_size=10, feature_dim=5)).eval()
    with torch.no_grad():
        model.attention.weight.copy_(torch.eye(2))
    out, _ = model.attend_states(torch.tensor([[[1.0, 0.0]]]), torch.tensor([[[1.0, 0.0], [0.0, 1.0]]]),
                                 torch.tensor([[True, True]]))
    torch.testing.assert_close(out, torch.tensor([[[0.731059, 0.268941]]]), atol=1e-6, rtol=0)
    assert model.attention_out is None
    saved = TranslatorConfig().to_dict()
    del saved["speaker_attention"]  # a checkpoint from before the option
    assert TranslatorConfig.from_dict(saved).speaker_attention is False
    assert TranslatorConfig().speaker_attention is True


def test_attend_accepts_any_text_representation_and_blind_vision_ignores_features():
    model = _tiny_model(blind_vision=True)
    states = torch.randn(2, 3, 8)  # e.g. an agent's own instruction states, hidden size H
    feats = torch.randn(2, 2, 133)
    mask = torch.ones(2, 2, dtype=torch.bool)
    a = model.attend(states, torch.ones(2, 3, dtype=torch.bool), feats, mask)
    feats[..., :5] = torch.randn(2, 2, 5)  # new visual features, same angles
    b = model.attend(states, torch.ones(2, 3, dtype=torch.bool), feats, mask)
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    with pytest.raises(ValueError, match="candidate features have size 7"):
        model.attend(states, torch.ones(2, 3, dtype=torch.bool), torch.randn(2, 2, 7), mask)
