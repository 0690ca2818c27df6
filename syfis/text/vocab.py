"""A word-level vocabulary built from the training texts and saved with the checkpoint."""

from __future__ import annotations

import hashlib
import re
from collections import Counter
from collections.abc import Iterable

PAD, UNK, BOS, EOS = "<pad>", "<unk>", "<bos>", "<eos>"
SPECIALS = (PAD, UNK, BOS, EOS)
PAD_ID, UNK_ID, BOS_ID, EOS_ID = range(4)

_WORD = re.compile(r"[a-z0-9]+(?:'[a-z]+)?|[^\sa-z0-9]")


def instruction_words(text: str) -> list[str]:
    """Lower-cased words and punctuation marks, each a token of its own (as BERT's uncased basic tokenizer
    splits them): the unit every tokenizer of the text model starts from, and the words the FG-R2R
    sub-instruction spans of the environment are aligned to."""
    return _WORD.findall(text.lower())


class Vocab:
    """Token <-> id. Ids 0-3 are ``<pad> <unk> <bos> <eos>``; words follow by falling count, then A-Z."""

    def __init__(self, tokens: list[str]) -> None:
        if tuple(tokens[: len(SPECIALS)]) != SPECIALS:
            raise ValueError(f"a vocabulary must start with {SPECIALS}")
        if len(set(tokens)) != len(tokens):
            raise ValueError("a vocabulary must not repeat tokens")
        self.tokens = list(tokens)
        self.index = {t: i for i, t in enumerate(self.tokens)}

    @classmethod
    def build(cls, texts: Iterable[str], min_count: int = 1) -> Vocab:
        counts = Counter(tok for text in texts for tok in instruction_words(text))
        words = sorted((w for w, c in counts.items() if c >= min_count and w not in SPECIALS),
                       key=lambda w: (-counts[w], w))
        return cls(list(SPECIALS) + words)

    def __len__(self) -> int:
        return len(self.tokens)

    def encode_words(self, text: str) -> list[int]:
        return [self.index.get(t, UNK_ID) for t in instruction_words(text)]

    # the interface the translator's data pipeline reads (shared with ``syfis.text.encoder.TextCodec``)
    encode = encode_words
    pad_id, unk_id, bos_id, eos_id = PAD_ID, UNK_ID, BOS_ID, EOS_ID

    def decode(self, ids: Iterable[int]) -> list[str]:
        return [self.tokens[i] if 0 <= i < len(self.tokens) else UNK for i in ids]

    def digest(self) -> str:
        """A short fingerprint: two vocabularies with the same digest map every word to the same id."""
        return hashlib.blake2b("\n".join(self.tokens).encode("utf-8"), digest_size=8).hexdigest()

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Vocab) and self.tokens == other.tokens
