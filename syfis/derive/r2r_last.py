"""R2R-Last (Chen et al. 2021, HAMT): every R2R instruction replaced by its last sentence.

The sentence rule, decided on the 17,409 instructions of R2R train / val_seen / val_unseen
(``docs/data.md`` has the counts and examples):

- A sentence ends at a run of ``.``, ``!`` or ``?`` (with any closing quote or bracket after it) that is
  followed by whitespace, by the end of the text, or directly by a letter when the word before it has
  two or more letters: annotators often left out the blank (``"stairs.Then go up"``; 203 of the texts).
- Dotted single letters (``T.V.``) are an abbreviation, not an end, unless a capital follows after a blank.
- A line break ends a sentence: 69 texts (12 of them in val) are written one step per line, often
  without periods (``"Go to the white rug\\r\\nGo to the brown rug\\r\\n..."``).
- A piece without a letter or digit (a stray ``"."`` after the last sentence) is not a sentence.
- Stray punctuation at a sentence's end is dropped: of a closing run of ``.,;:!?`` (blanks between
  allowed) only its first run of terminators stays (``"the rug.,."`` and ``"the rug,."`` -> ``"the rug."``,
  ``"stop ,"`` -> ``"stop"``; ``"Go down..."``, ``"Why?!"`` and ``"the table ."`` unchanged).
- ``"Stop."`` or ``"Wait there."`` is a sentence of its own: the last sentence can be that short.
- The result is stripped of surrounding whitespace (most R2R texts end in a blank or a newline);
  a text without a final terminator ends with its last words. Everything else stays as written.
"""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

from syfis.io.atomicfile import write_text_atomic

# an end mark: terminators plus closers, then a blank / the end / a letter
_END = re.compile(r"[.!?]+[\"')\]]*(?=\s|$|[A-Za-z])")
_WORD_BEFORE = re.compile(r"([A-Za-z]+)$")
_DOTTED = re.compile(r"(?:^|[^A-Za-z])(?:[A-Za-z]\.){2,}$")  # "T.V." up to its last dot
_HAS_WORD = re.compile(r"[A-Za-z0-9]")
_LINE_BREAK = re.compile(r"\r\n|\r|\n")
_CLOSING = re.compile(r"[.,;:!?](?:[\s.,;:!?]*[.,;:!?])?$")  # the punctuation a sentence ends with
_TERMINATORS = re.compile(r"[.!?]+")


def _is_boundary(text: str, start: int, end: int) -> bool:
    after = text[end:]
    if after and after[0].isalpha():
        # "right.Turn" ends a sentence; "T.V" (one letter before the dot) does not
        word = _WORD_BEFORE.search(text[:start])
        return word is not None and len(word.group(1)) >= 2
    rest = after.lstrip()
    # "the T.V. and" continues; "the T.V. Then" ends
    return not (_DOTTED.search(text[:end]) and rest[:1].islower())


def _clean_end(sentence: str) -> str:
    """``sentence`` with its closing punctuation reduced to the first run of terminators in it."""
    closing = _CLOSING.search(sentence)
    if closing is None or _TERMINATORS.fullmatch(closing.group(0)):
        return sentence  # "stop." and "table ." stay as written
    kept = _TERMINATORS.search(closing.group(0))
    return sentence[:closing.start()].rstrip() + (kept.group(0) if kept else "")


def _line_sentences(line: str) -> list[str]:
    out: list[str] = []
    begin = 0
    for m in _END.finditer(line):
        if not _is_boundary(line, m.start(), m.end()):
            continue
        out.append(line[begin:m.end()])
        begin = m.end()
    out.append(line[begin:])
    return out


def sentences(text: str) -> list[str]:
    """The sentences of an instruction, stripped, in order (pieces without letters or digits dropped)."""
    pieces = (p for line in _LINE_BREAK.split(text) for p in _line_sentences(line))
    # a piece is kept only with a word in it; a stray "." or ",." after a sentence is not one
    return [_clean_end(p.strip()) for p in pieces if _HAS_WORD.search(p)]


def last_sentence(text: str) -> str:
    """The instruction's last sentence; the stripped text itself when it has no sentence with words."""
    found = sentences(text)
    return found[-1] if found else text.strip()


def derive_r2r_last(r2r: list[dict]) -> list[dict]:
    """R2R records with each instruction replaced by its last sentence; everything else (ids) unchanged."""
    out = []
    for rec in r2r:
        new = copy.deepcopy(rec)
        new["instructions"] = [last_sentence(t) for t in rec["instructions"]]
        out.append(new)
    return out


def write_r2r_last(records: list[dict], out: str | Path) -> Path:
    """R2R's own record layout (keys in their order), indented 2."""
    return write_text_atomic(json.dumps(records, indent=2), out)
