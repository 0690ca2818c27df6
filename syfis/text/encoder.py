"""The text representation the translator reads: the agent's language branch (BERT-style), frozen.

The paper feeds the translator "the pre-trained BERT representation" in pre-training and inside the
agent alike. syfis does the same: ``syfis train-translator --text-encoder CKPT`` encodes every SyFiS text
with the language branch (word + position embeddings and ``lalayer`` BERT layers) of

- a ``syfis train-agent`` checkpoint (the sample world: a baseline agent trained first), or
- PREVALENT / Recurrent-VLN-BERT ``pytorch_model.bin`` with its BERT ``vocab.txt`` (paper size),

and the translator's text LSTM reads those token states. Inside the agent the LSTM reads the agent's own
token states X, which the same weights produce when the agent is initialised from that checkpoint. The
encoder's tokenizer is also the generation head's vocabulary, so every SIG target is a token the agent
can spell.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from syfis.errors import DataError
from syfis.runtime.checkpointing import read_weights, state_digest
from syfis.text.bert import BertEmbeddings, BertLayer, extended_mask
from syfis.text.config import TextConfig
from syfis.text.pretrained import PRETRAINED_HINT, is_agent_checkpoint, map_pretrained_keys, unwrap_state_dict
from syfis.text.tokenizer import AgentTokenizer, WordPieceTokenizer, tokenizer_from_dict
from syfis.text.vocab import instruction_words

PREFIXES = ("vln_bert.embeddings.", "vln_bert.lalayer.")


class TextEncoder(nn.Module):
    """[CLS] w1..wn [SEP] ids (B, L) -> token states (B, L, H); always frozen and in eval mode."""

    def __init__(self, config: TextConfig, vocab_size: int, pad_id: int) -> None:
        super().__init__()
        self.config = config
        self.pad_id = pad_id
        self.hidden = config.hidden
        self.embeddings = BertEmbeddings(config, vocab_size)
        self.lalayer = nn.ModuleList(BertLayer(config) for _ in range(config.la_layers))
        for p in self.parameters():
            p.requires_grad_(False)
        super().train(False)

    def train(self, mode: bool = True) -> TextEncoder:
        return super().train(False)  # a fixed representation: no dropout, ever

    @torch.no_grad()
    def forward(self, ids: torch.Tensor) -> torch.Tensor:
        x = self.embeddings(ids)
        ext = extended_mask(ids != self.pad_id, x.dtype)
        for layer in self.lalayer:
            x = layer(x, ext)
        return x


@dataclass(frozen=True)
class TextCodec:
    """Texts -> token ids of one tokenizer, with the ids that play BOS / EOS / PAD."""

    tokenizer: AgentTokenizer

    @property
    def pad_id(self) -> int:
        return self.tokenizer.pad_id

    @property
    def bos_id(self) -> int:
        return self.tokenizer.cls_id

    @property
    def eos_id(self) -> int:
        return self.tokenizer.sep_id

    @property
    def unk_id(self) -> int:
        return self.tokenizer.unk_id

    def encode(self, text: str) -> list[int]:
        return [i for w in instruction_words(text) for i in self.tokenizer.pieces(w)]

    def digest(self) -> str:
        return self.tokenizer.digest()

    @property
    def tokens(self) -> list[str]:
        return self.tokenizer.tokens

    def __len__(self) -> int:
        return len(self.tokenizer)


def unknown_rate(codec, texts: list[str]) -> tuple[int, int]:
    """(words the translator's vocabulary can only spell with an unknown token, words) over ``texts``:
    the share of the instructions it cannot represent. ``codec``: a ``TextCodec`` or a ``Vocab``."""
    unknown = total = 0
    for text in texts:
        for w in instruction_words(text):
            total += 1
            unknown += int(codec.unk_id in codec.encode(w))
    return unknown, total


def _from_agent_checkpoint(raw: dict, path: Path) -> tuple[TextConfig, AgentTokenizer, dict]:
    config = TextConfig.part_of(raw["config"], source=f"{path} config")
    return config, tokenizer_from_dict(raw["tokenizer"]), raw["model"]


def _from_prevalent(raw: object, path: Path, vocab_txt: Path | None) -> tuple[TextConfig, AgentTokenizer,
                                                                              dict]:
    if vocab_txt is None:
        raise DataError(path, "", "BERT-style weights need their vocab.txt", "pass --vocab vocab.txt")
    state = map_pretrained_keys(unwrap_state_dict(raw, path))
    tokenizer = WordPieceTokenizer.from_file(vocab_txt)
    emb = state.get("vln_bert.embeddings.word_embeddings.weight")
    if emb is None:
        raise DataError(path, "vln_bert.embeddings.word_embeddings.weight", "no word embeddings",
                        "pass PREVALENT's pytorch_model.bin")
    layers = {int(k.split(".")[2]) for k in state if k.startswith("vln_bert.lalayer.")}
    # BERT-base (TextConfig's defaults, the agent's "paper" preset) at the width and depth of the file
    config = TextConfig().override(hidden=int(emb.shape[1]), la_layers=len(layers) or 9)
    return config, tokenizer, state


def load_text_encoder(path: str | Path, vocab_txt: str | Path | None = None
                      ) -> tuple[TextEncoder, AgentTokenizer, dict]:
    """The frozen language branch of an agent checkpoint or of PREVALENT weights; every tensor of the
    encoder must come from the file (a partly fresh text representation is refused).

    Returns (encoder, its tokenizer, a description saved in the translator checkpoint)."""
    path = Path(path)
    raw = read_weights(path, PRETRAINED_HINT, "text encoder weights")
    if is_agent_checkpoint(raw):
        config, tokenizer, state = _from_agent_checkpoint(raw, path)
    else:
        config, tokenizer, state = _from_prevalent(raw, path, Path(vocab_txt) if vocab_txt else None)
    encoder = TextEncoder(config, len(tokenizer), tokenizer.pad_id)
    own = encoder.state_dict()
    picked = {}
    for key in own:
        src = "vln_bert." + key
        if src not in state:
            raise DataError(path, src, "the text encoder's tensor is missing from the weights",
                            "pass a checkpoint holding the agent's whole language branch")
        if tuple(state[src].shape) != tuple(own[key].shape):
            raise DataError(path, src, f"tensor has shape {tuple(state[src].shape)}, the encoder's is "
                            f"{tuple(own[key].shape)}", "pass the vocab.txt that belongs to these weights")
        picked[key] = state[src]
    encoder.load_state_dict(picked, strict=True)
    # the digest names these weights: train-agent checks that the agent starts from the same branch
    info = {"config": config.to_dict(), "tokenizer": tokenizer.to_dict(), "source": str(path),
            "digest": state_digest(encoder.state_dict())}
    return encoder, tokenizer, info


def text_encoder_from_info(info: dict) -> tuple[TextEncoder, AgentTokenizer]:
    """An (unloaded) encoder of the shape a translator checkpoint describes; its weights are in the
    translator's state dict under ``text_encoder.*``."""
    # older checkpoints recorded the whole agent config: its text-model part is the encoder's
    config = TextConfig.part_of(info["config"], source="text encoder config")
    tokenizer = tokenizer_from_dict(info["tokenizer"])
    return TextEncoder(config, len(tokenizer), tokenizer.pad_id), tokenizer
