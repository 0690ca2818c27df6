"""Canonical landmark labels: raw detector / annotation labels → the label a sentence names, or a drop.

Two steps, both documented in docs/landmarks.md ("Label hygiene"):

1. **Spelling rules** (:func:`clean_label`, fixed in code because they are about the *form* of a label):
   lower case, ``#`` → space, annotators' room qualifiers cut (``/otherroom``, ``\\other room``,
   ``/ room above``, ``/outside``), ``/w …``, ``w/ …`` and ``with …`` cut, of ``a / b`` alternatives the
   first kept, parentheses, ``;?'.`` and trailing numbers (``window5``) removed.
2. **The curated table** ``vocab/landmark_canonical.tsv``, looked up with the cleaned label:
   ``map<TAB>label<TAB>canonical`` (typos, plurals, spellings), ``drop<TAB>label<TAB>reason`` (labels that
   name no object: "unknown", "objects", "clutter"), ``group<TAB>name<TAB>member, member, …`` (synonym
   groups: different labels of one kind of object, e.g. sofa/couch). A label the table does not list is
   kept as cleaned. Map chains are followed (``a → b → c``); a cycle, a label listed twice, a line of
   an unknown kind or a group member that the table maps elsewhere is refused with file and line.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from syfis.counts import Counts
from syfis.errors import DataError
from syfis.io.resources import read_vocab_text

CANONICAL_FILE = "landmark_canonical.tsv"
KINDS = ("map", "drop", "group")
EMPTY_REASON = "nothing left after the spelling rules"

_QUALIFIER = re.compile(r"\s*(?:[/\\]\s*)?(?:other\s*room|room above|outside)\s*$")
_WITH = re.compile(r"\s*(?:/w\b|\bw/|\bwith\b).*$")
_PARENS = re.compile(r"\([^)]*\)?")
_PUNCT = re.compile(r"[;?'.\"!]")
_TRAILING_NUMBER = re.compile(r"\s*\d+$")


def clean_label(raw: str) -> str:
    """The spelling rules (step 1 above); may return "" (the label is then dropped)."""
    text = raw.replace("#", " ").lower()
    text = _PUNCT.sub("", _PARENS.sub(" ", text))
    text = _QUALIFIER.sub("", text)
    text = _WITH.sub("", text)
    text = re.split(r"\s*[/\\]\s*", text)[0]  # of "art / statue" the first alternative
    text = _TRAILING_NUMBER.sub("", text.strip())
    return " ".join(text.replace("-", " ").split())


@dataclass
class LabelCanon:
    """The canonical-label table. ``counts``: what :meth:`canonical` changed, one count per distinct raw
    label met (reasons ``unchanged``, ``spelling``, ``mapped``, ``dropped: <reason>``)."""

    mapping: dict[str, str]
    drops: dict[str, str]
    groups: dict[str, str]  # canonical label -> its group's name
    source: str = ""
    counts: Counts = field(default_factory=Counts)
    _memo: dict[str, str | None] = field(default_factory=dict, repr=False)

    def canonical(self, raw: str) -> str | None:
        """The canonical label of ``raw``, or None when it is dropped (see :meth:`drop_reason`)."""
        if raw in self._memo:
            return self._memo[raw]
        reason, label = self._resolve(raw)
        self._memo[raw] = label
        self.counts.add(reason, raw)
        return label

    def drop_reason(self, raw: str) -> str:
        """Why ``raw`` is dropped; "" when it is kept."""
        reason, label = self._resolve(raw)
        return "" if label is not None else reason.removeprefix("dropped: ")

    def group(self, label: str) -> str:
        """The name of the synonym group of a canonical label (itself when it is in none)."""
        return self.groups.get(label, label)

    def _resolve(self, raw: str) -> tuple[str, str | None]:
        cleaned = clean_label(raw)
        if not cleaned:
            return f"dropped: {EMPTY_REASON}", None
        label = self.mapping.get(cleaned, cleaned)
        if label in self.drops:
            return f"dropped: {self.drops[label]}", None
        if label != cleaned:
            return "mapped", label
        return ("unchanged" if cleaned == " ".join(raw.lower().split()) else "spelling"), label

    def report(self, raw_counts: Mapping[str, int]) -> Counts:
        """What the table changes in a label census (raw label → occurrences), weighted by occurrences."""
        out = Counts()
        for raw, n in raw_counts.items():
            reason, label = self._resolve(raw)
            out.add(reason, f"{raw} -> {label}" if label is not None and label != raw else raw, n=n)
        return out


def _fields(line: str) -> list[str]:
    return [part.strip() for part in line.split("#", 1)[0].split("\t")] if "\t" in line else [line.strip()]


def parse_canonical(lines: Iterable[str], source: str = "<canonical labels>") -> LabelCanon:
    mapping: dict[str, str] = {}
    drops: dict[str, str] = {}
    seen: dict[str, int] = {}
    group_lines: list[tuple[int, str, list[str]]] = []
    for lineno, line in enumerate(lines, start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = _fields(line)
        where = f"line {lineno}"
        if parts[0] not in KINDS:
            raise DataError(source, where, f"unknown key {parts[0]!r}",
                            "each line is `map<TAB>label<TAB>canonical`, `drop<TAB>label<TAB>reason` or "
                            "`group<TAB>name<TAB>member, member, ...`")
        if len(parts) != 3 or not parts[1] or not parts[2]:
            raise DataError(source, where, f"expected 3 tab-separated fields, got {len(parts)}: {line!r}",
                            f"write `{parts[0]}<TAB>...<TAB>...`")
        kind, key, value = parts[0], parts[1].lower(), parts[2]
        if kind == "group":
            group_lines.append((lineno, key, [m.strip().lower() for m in value.split(",") if m.strip()]))
            continue
        if key in seen:
            raise DataError(source, where, f"label {key!r} is listed twice (first on line {seen[key]})",
                            "keep one line per label")
        seen[key] = lineno
        (mapping if kind == "map" else drops)[key] = value.lower() if kind == "map" else value
    resolved = {key: _follow(key, mapping, seen, source) for key in mapping}
    return LabelCanon(resolved, drops, _groups(group_lines, resolved, source), source)


def _follow(key: str, mapping: dict[str, str], seen: dict[str, int], source: str) -> str:
    chain = [key]
    while chain[-1] in mapping:
        nxt = mapping[chain[-1]]
        if nxt in chain:
            cycle = " -> ".join([*chain[chain.index(nxt):], nxt])
            raise DataError(source, f"line {seen[key]}", f"the map has a cycle: {cycle}",
                            "map every label of the cycle to one canonical label")
        chain.append(nxt)
    return chain[-1]


def _groups(group_lines: list[tuple[int, str, list[str]]], mapping: dict[str, str],
            source: str) -> dict[str, str]:
    groups: dict[str, str] = {}
    first: dict[str, int] = {}
    for lineno, name, members in group_lines:
        for label in dict.fromkeys([name, *members]):
            if label in mapping:
                raise DataError(source, f"line {lineno}", f"group member {label!r} is not canonical: the "
                                f"table maps it to {mapping[label]!r}", f"list {mapping[label]!r} instead")
            if label in groups:
                raise DataError(source, f"line {lineno}", f"label {label!r} is in two groups "
                                f"({groups[label]!r} on line {first[label]} and {name!r})",
                                "a label belongs to one synonym group")
            groups[label], first[label] = name, lineno
    return groups


def load_canonical(path: str | Path | None = None) -> LabelCanon:
    """The canonical-label table at ``path`` (default: the committed ``vocab/landmark_canonical.tsv``)."""
    path, text = read_vocab_text(path, CANONICAL_FILE, "canonical-label table",
                                 f"pass a TSV in the format of vocab/{CANONICAL_FILE}")
    return parse_canonical(text.splitlines(), str(path))
