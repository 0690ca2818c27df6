"""Deriving the landmark vocabulary from instructions: nouns and noun-compound phrases (spaCy).

Each noun chunk contributes its head noun and, when it has noun modifiers (``dining table``,
``living room``), its compound phrase. Forms are grouped by lemma; the most frequent surface form is
the landmark, the other forms become its synonyms (``stairs,stair``). Heads and modifiers on the
curated stop-list (directions, distances, path words, mis-tagged verbs: ``vocab/landmark_stoplist.txt``)
are dropped, and a landmark must occur at least ``min_count`` times.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

MAX_PHRASE_WORDS = 3


@dataclass(frozen=True)
class VocabEntry:
    forms: tuple[str, ...]  # the landmark first, then its other surface forms by frequency
    count: int


def _usable(token, stop: set[str]) -> bool:
    text = token.text.lower()
    return (token.is_alpha and len(text) > 1 and not token.like_num and text not in stop
            and token.lemma_.lower() not in stop)


def _modifier(token, stop: set[str]) -> bool:
    """A noun (or -ing form: "sitting area") modifying the head, not a sentence-initial imperative."""
    if token.dep_ not in ("compound", "amod") or token.is_sent_start:
        return False
    return (token.pos_ in ("NOUN", "PROPN") or token.tag_ == "VBG") and _usable(token, stop)


def chunk_terms(chunk, stop: set[str], head_stop: frozenset[str] = frozenset()
                ) -> list[tuple[tuple[str, ...], tuple[str, ...]]]:
    """(surface words, lemma words) of the landmark terms in one noun chunk: the head, its compound."""
    root = chunk.root
    if root.pos_ != "NOUN" or not _usable(root, stop | head_stop):
        return []
    terms = [((root.text.lower(),), (root.lemma_.lower(),))]
    modifiers = []
    for token in reversed(list(chunk)[: root.i - chunk.start]):
        if _modifier(token, stop):
            modifiers.insert(0, token)
            continue
        if token.dep_ == "compound" or (modifiers and token.dep_ == "amod" and token.pos_ == "NOUN"):
            # A rejected word inside the compound ("Exit bedroom", a sentence-initial imperative):
            # the rest would be a truncated phrase, so keep only the head.
            modifiers = []
        break
    if modifiers and len(modifiers) < MAX_PHRASE_WORDS:
        words = [*modifiers, root]
        # Only the head is inflected ("dining tables"); keep modifiers as written.
        terms.append((tuple(t.text.lower() for t in words),
                      tuple(t.text.lower() for t in modifiers) + (root.lemma_.lower(),)))
    return terms


def count_terms(texts: Iterable[str], nlp, stop: set[str], head_stop: set[str] | None = None,
                batch_size: int = 256) -> dict[tuple, Counter]:
    """Lemma key → Counter of surface forms, over the noun chunks of ``texts``."""
    forms: dict[tuple, Counter] = defaultdict(Counter)
    heads = frozenset(head_stop or ())
    for doc in nlp.pipe(texts, batch_size=batch_size):
        for chunk in doc.noun_chunks:
            for surface, lemma in chunk_terms(chunk, stop, heads):
                forms[lemma][" ".join(surface)] += 1
    return forms


def select_entries(forms: dict[tuple, Counter], min_count: int) -> list[VocabEntry]:
    """Entries occurring ≥ min_count times, most frequent first (ties alphabetical)."""
    entries = []
    taken: set[str] = set()
    for _lemma, counter in forms.items():
        total = sum(counter.values())
        if total < min_count:
            continue
        ranked = sorted(counter.items(), key=lambda kv: (-kv[1], kv[0]))
        entries.append(VocabEntry(tuple(f for f, _ in ranked), total))
    entries.sort(key=lambda e: (-e.count, e.forms[0]))
    out = []
    for entry in entries:
        # A form may only name one landmark ("glasses" lemmatised two ways, say): the more frequent wins.
        forms = tuple(f for f in entry.forms if f not in taken)
        if forms:
            taken.update(forms)
            out.append(VocabEntry(forms, entry.count))
    return out


def instructions_of(r2r_file: str | Path) -> list[str]:
    from syfis.world.episodes import read_episodes

    return [text for ep in read_episodes(r2r_file) for text in ep.instructions if text.strip()]


def format_vocabulary(entries: list[VocabEntry], header: list[str]) -> str:
    lines = [f"# {h}" for h in header]
    lines += [",".join(e.forms) for e in entries]
    return "\n".join(lines) + "\n"


def overlap(entries: list[VocabEntry], reference: Iterable[str]) -> dict[str, int]:
    """How many landmarks (by any of their forms) are in a reference label list, and its size."""
    ref = {" ".join(r.strip().lower().split()) for r in reference if r.strip()}
    shared = sum(1 for e in entries if any(f in ref for f in e.forms))
    return {"landmarks": len(entries), "reference": len(ref), "shared": shared}
