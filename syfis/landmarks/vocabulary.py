"""Label vocabularies for open-vocabulary detectors: one landmark per line, optional synonyms.

A line ``refrigerator,fridge`` makes one landmark, ``refrigerator``; its prompt embedding averages the
embeddings of all the listed names (docs/design.md §4). Blank lines and lines starting with ``#`` are ignored.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from syfis.errors import DataError


@dataclass(frozen=True)
class Vocabulary:
    """Landmarks in file order; ``synonyms[i]`` lists the names of landmark i (the landmark first)."""

    synonyms: tuple[tuple[str, ...], ...]
    source: str = ""

    @property
    def labels(self) -> list[str]:
        return [names[0] for names in self.synonyms]

    def __len__(self) -> int:
        return len(self.synonyms)

    def digest(self) -> str:
        """A content hash that ignores comments, blank lines and surrounding whitespace."""
        text = json.dumps([list(names) for names in self.synonyms], ensure_ascii=False)
        return "blake2b:" + hashlib.blake2b(text.encode("utf-8"), digest_size=16).hexdigest()


def parse_vocabulary(lines: list[str], source: str = "<vocabulary>") -> Vocabulary:
    seen: dict[str, int] = {}
    entries: list[tuple[str, ...]] = []
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        names = tuple(" ".join(part.split()) for part in line.split(","))
        if any(not name for name in names):
            raise DataError(source, f"line {lineno}", f"empty synonym in {line!r}",
                            "write synonyms as `landmark,synonym,...` without empty items")
        if names[0] in seen:
            raise DataError(source, f"line {lineno}",
                            f"landmark {names[0]!r} is listed twice (first on line {seen[names[0]]})",
                            "merge the two lines into one line of synonyms")
        seen[names[0]] = lineno
        entries.append(tuple(dict.fromkeys(names)))
    if not entries:
        raise DataError(source, "", "the landmark vocabulary is empty",
                        "give one landmark per line, e.g. build it with `syfis vocab landmarks`")
    return Vocabulary(tuple(entries), source)


def read_vocabulary(path: str | Path) -> Vocabulary:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DataError(path, "", "vocabulary file not found",
                        "pass --vocab FILE, or build the default with `syfis vocab landmarks`") from None
    except (OSError, UnicodeDecodeError) as e:
        raise DataError(path, "", f"cannot read the vocabulary: {e}") from None
    return parse_vocabulary(text.splitlines(), str(path))
