"""Counting which relation people put before each landmark noun in R2R instructions (spaCy parse).

"walk into the kitchen" -> (kitchen, into); "stop next to the chair" -> (chair, next to); "exit the
bedroom" -> (bedroom, exit); "wait in front of the fridge" -> (fridge, in front of). Only relations
governed by a motion verb (:data:`syfis.motion.extract.MOTION_VERBS`) count: "the picture on the wall"
says where a picture hangs, not how one moves to the wall. Nouns are counted by lemma, and compounds
("living room", "kitchen counter") besides under their own name. Uses the same pipeline as
``syfis vocab motion`` (:func:`syfis.motion.extract.load_motion_pipeline`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable

from syfis.motion.extract import MOTION_VERBS
from syfis.motion.spatial import normalise_relation

NOUN_POS = frozenset({"NOUN", "PROPN"})
# Words between a preposition and its verb that keep the verb in charge ("go straight into", "walk out
# into", "turn left at").
_BRIDGES = frozenset({"ADV", "ADP", "PART"})


def _verb_above(tok, steps: int = 2):
    """The motion verb that governs ``tok`` through at most ``steps`` adverbs / particles, or None."""
    head = tok.head
    for _ in range(steps + 1):
        if head.pos_ == "VERB":
            return head if head.lemma_.lower() in MOTION_VERBS else None
        if head.pos_ not in _BRIDGES or head.head is head:
            return None
        head = head.head
    return None


def _relation_of_pobj(noun):
    """(relation, governing token) of a prepositional object, following "next to", "out of", ..."""
    prep = noun.head
    word = prep.lower_
    up = prep.head
    if word == "of":
        if up.lower_ == "out":
            return "out of", up
        if up.lower_ == "front" and up.head.lower_ == "in":
            return "in front of", up.head
        if up.lower_ in ("left", "right") and up.dep_ == "pobj" and up.head.lower_ == "to":
            return f"{up.lower_} of", up.head
        return None, None
    if word == "to" and up.lower_ == "next":
        return "next to", up
    if word == "from" and up.lower_ == "away":
        return "away from", up
    return normalise_relation(word), prep


def relations_in_doc(doc) -> list[tuple[str, str]]:
    """(noun, relation) pairs of a parsed text, in text order; compounds give a second pair."""
    out = []
    for tok in doc:
        if tok.pos_ not in NOUN_POS:
            continue
        target = tok
        if tok.dep_ == "conj" and tok.head.pos_ in NOUN_POS:  # "past the couch and the chair"
            target = tok.head
        rel, anchor = None, None
        if target.dep_ == "pobj" and target.head.pos_ in ("ADP", "ADV", "PART", "SCONJ"):
            rel, anchor = _relation_of_pobj(target)
            if anchor is not None and _verb_above(anchor, 3) is None and not (
                    anchor.pos_ == "VERB" and anchor.lemma_.lower() in MOTION_VERBS):
                rel = None
        elif target.dep_ == "dobj" and target.head.pos_ == "VERB":
            verb = target.head.lemma_.lower()
            rel = verb if verb in MOTION_VERBS else None
        if rel is None:
            continue
        lemma = tok.lemma_.lower()
        out.append((lemma, rel))
        mods = [c for c in tok.lefts if c.dep_ in ("compound", "amod") and c.pos_ in NOUN_POS | {"VERB"}
                and c.i == tok.i - 1]
        if mods:
            out.append((f"{mods[-1].lower_} {lemma}", rel))
    return out


def count_relations(texts: Iterable[str], nlp, batch_size: int = 256,
                    progress: Callable[[int], None] | None = None) -> tuple[dict[str, Counter], int]:
    """noun -> Counter(relation) over ``texts``, and how many texts were parsed."""
    counts: dict[str, Counter] = {}
    done = 0
    for doc in nlp.pipe(texts, batch_size=batch_size):
        for noun, rel in relations_in_doc(doc):
            counts.setdefault(noun, Counter())[rel] += 1
        done += 1
        if progress is not None:
            progress(done)
    return counts, done
