"""Instruction tokenizers of the text model: the project's word vocabulary, or a BERT ``vocab.txt`` WordPiece.

Both start from :func:`syfis.text.vocab.instruction_words` (lower-cased words and punctuation, as BERT's
uncased basic tokenizer splits them) and return, for every token, the index of the word it came from, so
word-level labels (sub-instruction spans, translator targets) carry over to tokens.
"""

from __future__ import annotations

import hashlib
import unicodedata
from dataclasses import dataclass
from pathlib import Path

from syfis.errors import DataError
from syfis.text.vocab import BOS_ID, EOS_ID, PAD_ID, UNK_ID, Vocab


@dataclass(frozen=True)
class Encoded:
    ids: list[int]  # [CLS] tokens... [SEP]
    word_index: list[int]  # per id; -1 for [CLS] / [SEP]
    last_piece: list[bool]  # per id: the token ends its word


class AgentTokenizer:
    kind: str
    tokens: list[str]
    cls_id: int
    sep_id: int
    pad_id: int
    unk_id: int

    def pieces(self, word: str) -> list[int]:  # pragma: no cover - abstract
        raise NotImplementedError

    def __len__(self) -> int:
        return len(self.tokens)

    def digest(self) -> str:
        return hashlib.blake2b("\n".join(self.tokens).encode("utf-8"), digest_size=8).hexdigest()

    def encode(self, words: list[str], max_len: int) -> Encoded:
        """``max_len`` counts [CLS] and [SEP]; longer instructions are cut at a word boundary."""
        ids, word_index, last = [self.cls_id], [-1], [False]
        for w, word in enumerate(words):
            pieces = self.pieces(word)
            if len(ids) + len(pieces) > max_len - 1:
                break
            ids.extend(pieces)
            word_index.extend([w] * len(pieces))
            last.extend([False] * (len(pieces) - 1) + [True])
        ids.append(self.sep_id)
        word_index.append(-1)
        last.append(False)
        return Encoded(ids, word_index, last)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "tokens": list(self.tokens), "digest": self.digest()}


class WordTokenizer(AgentTokenizer):
    """The project's own word vocabulary (``syfis.text.vocab.Vocab``: pad, unk, bos, eos, ...).

    ``<bos>`` plays [CLS] and ``<eos>`` plays [SEP].
    """

    kind = "word"

    def __init__(self, tokens: list[str]) -> None:
        self.vocab = Vocab(tokens)
        self.tokens = self.vocab.tokens
        self.cls_id, self.sep_id, self.pad_id, self.unk_id = BOS_ID, EOS_ID, PAD_ID, UNK_ID

    @classmethod
    def build(cls, texts: list[str], min_count: int = 1) -> WordTokenizer:
        return cls(Vocab.build(texts, min_count=min_count).tokens)

    def pieces(self, word: str) -> list[int]:
        return [self.vocab.index.get(word, self.unk_id)]


def _strip_accents(text: str) -> str:
    return "".join(c for c in unicodedata.normalize("NFD", text) if unicodedata.category(c) != "Mn")


class WordPieceTokenizer(AgentTokenizer):
    """Greedy longest-match-first WordPiece over a BERT ``vocab.txt`` (uncased: lower case, no accents)."""

    kind = "wordpiece"

    def __init__(self, tokens: list[str], source: str = "vocab.txt", max_chars: int = 100) -> None:
        self.tokens = list(tokens)
        self.index = {t: i for i, t in enumerate(self.tokens)}
        missing = [t for t in ("[PAD]", "[UNK]", "[CLS]", "[SEP]") if t not in self.index]
        if missing:
            raise DataError(
                source,
                "",
                f"not a BERT vocabulary: it lacks {', '.join(missing)}",
                "pass the vocab.txt that came with the BERT / PREVALENT weights",
            )
        self.pad_id, self.unk_id = self.index["[PAD]"], self.index["[UNK]"]
        self.cls_id, self.sep_id = self.index["[CLS]"], self.index["[SEP]"]
        self.max_chars = max_chars

    @classmethod
    def from_file(cls, path: str | Path) -> WordPieceTokenizer:
        path = Path(path)
        try:
            lines = path.read_text(encoding="utf-8").split("\n")
        except OSError as e:
            raise DataError(path, "", f"cannot read vocabulary: {e}") from None
        if lines and lines[-1] == "":
            lines.pop()
        return cls([line.rstrip("\r") for line in lines], source=str(path))

    def pieces(self, word: str) -> list[int]:
        word = _strip_accents(word)
        if len(word) > self.max_chars:
            return [self.unk_id]
        out, start = [], 0
        while start < len(word):
            end = len(word)
            found = None
            while start < end:
                piece = word[start:end] if start == 0 else "##" + word[start:end]
                if piece in self.index:
                    found = self.index[piece]
                    break
                end -= 1
            if found is None:
                return [self.unk_id]
            out.append(found)
            start = end
        return out


def tokenizer_from_dict(data: dict) -> AgentTokenizer:
    if data["kind"] == "word":
        tok: AgentTokenizer = WordTokenizer(data["tokens"])
    elif data["kind"] == "wordpiece":
        tok = WordPieceTokenizer(data["tokens"])
    else:
        raise DataError("checkpoint", "tokenizer", f"unknown tokenizer kind {data['kind']!r}")
    if tok.digest() != data["digest"]:
        raise DataError("checkpoint", "tokenizer", "the stored vocabulary does not match its recorded digest")
    return tok
