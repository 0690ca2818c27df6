"""Extracting motion phrases ("turn left", "walk past", "stop at") from navigation instructions with spaCy.

A phrase is a verb's lemma followed by the particles, prepositions and direction words right after
it. Its category comes from its words: a stopping verb is STOP; "left" / "right" make LEFT / RIGHT;
"up" / "down" (and climb / descend) make UP / DOWN; any other phrase of a motion verb is FORWARD.

The small English model mis-tags R2R's imperatives (docs/design.md §3): "left" in "turn left" becomes the
verb *leave*, and sentence-initial "Head", "Exit", "Turn" become nouns. :func:`add_motion_fixes`
adds an attribute ruler that corrects both before the lemmatizer runs.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from syfis.motion.rules import CATEGORIES

# "stay" and "remain" are left out: in R2R they mostly mean "keep to" ("stay to the right of the rug").
STOP_VERBS = frozenset({"stop", "wait", "halt", "stand", "pause", "finish", "end", "rest"})
# Verbs that say nothing alone ("make", "take the hallway"): only their phrases with following words count.
NEEDS_COMPLEMENT = frozenset({"make", "take", "use", "keep", "get", "start", "begin", "round", "come"})
TURN_VERBS = frozenset({"turn", "veer", "bear", "curve", "swing", "hang", "pivot", "rotate"})
UP_VERBS = frozenset({"climb", "ascend"})
DOWN_VERBS = frozenset({"descend"})
# Verbs of moving through a house; their phrases without a direction word are FORWARD.
TRAVEL_VERBS = frozenset({
    "walk", "go", "head", "move", "continue", "proceed", "exit", "enter", "leave", "cross", "pass",
    "follow", "travel", "keep", "step", "get", "come", "make", "take", "approach", "reach", "circle",
    "navigate", "run", "progress", "advance", "round", "traverse", "journey", "wander", "use",
    "return", "back", "cut", "loop", "stroll", "start", "begin", "jog", "hop",
})
MOTION_VERBS = STOP_VERBS | TURN_VERBS | UP_VERBS | DOWN_VERBS | TRAVEL_VERBS

# Words that may follow the verb inside a phrase besides prepositions and particles.
DIRECTION_WORDS = frozenset({
    "left", "right", "straight", "forward", "forwards", "ahead", "around", "back", "backward",
    "backwards", "up", "down", "upstairs", "downstairs", "out", "in", "inside", "outside", "through",
    "across", "along", "past", "slightly", "sharp", "sharply", "hard", "away", "over", "onward", "onwards",
    "towards", "toward", "into", "onto",
})
# Determiners that may sit between a verb and "left"/"right" ("take a left", "turn to your right").
_BRIDGE_WORDS = frozenset({"a", "an", "the", "your"})
MAX_PHRASE_WORDS = 3  # verb + two following words ("walk out of", "turn slightly left")
# Words that open the landmark and so end the phrase ("walk out [of the room]").
_NEVER_IN_PHRASE = frozenset({"of", "with", "for", "like", "than", "as", "if", "so", "that", "until"})


def add_motion_fixes(nlp, name: str = "motion_fixes"):
    """Add an attribute ruler that fixes the small model's errors on navigation imperatives.

    Runs after the model's own attribute ruler and before the lemmatizer, so lemmas follow the fixed tags.
    """
    if name in nlp.pipe_names:
        return nlp.get_pipe(name)
    before = "lemmatizer" if "lemmatizer" in nlp.pipe_names else None
    ruler = nlp.add_pipe("attribute_ruler", name=name, before=before) if before else \
        nlp.add_pipe("attribute_ruler", name=name)
    verbs = sorted(MOTION_VERBS)
    not_verb = {"NOT_IN": ["VERB", "AUX"]}
    for verb in verbs:
        # An imperative at the start of a sentence or clause, tagged as a noun / adjective / proper noun.
        ruler.add([[{"IS_SENT_START": True, "LOWER": verb, "POS": not_verb}]],
                  {"POS": "VERB", "TAG": "VB", "LEMMA": verb})
        ruler.add([[{"LOWER": {"IN": ["and", "then", ",", ";", "now"]}}, {"LOWER": verb, "POS": not_verb}]],
                  {"POS": "VERB", "TAG": "VB", "LEMMA": verb}, index=1)
    for side in ("left", "right"):
        # "turn left", "go right", "veer slightly left": a direction, never the verb *leave*.
        ruler.add([[{"LOWER": {"IN": verbs}}, {"LOWER": side}],
                   [{"LOWER": {"IN": verbs}}, {"POS": "ADV"}, {"LOWER": side}]],
                  {"POS": "ADV", "TAG": "RB", "LEMMA": side}, index=-1)
        # "take a left", "on your right", "to the left": a noun.
        ruler.add([[{"LOWER": {"IN": ["a", "the", "your", "my"]}},
                    {"LOWER": side, "POS": {"NOT_IN": ["ADJ"]}}]],
                  {"POS": "NOUN", "TAG": "NN", "LEMMA": side}, index=1)
    # Elsewhere "left" in R2R is a direction ("walk straight and left into the hall") unless someone did
    # the leaving ("the room you just left"); the later patterns win where both match.
    ruler.add([[{"LOWER": "left", "TAG": {"IN": ["VBD", "VBN"]}}]],
              {"POS": "ADV", "TAG": "RB", "LEMMA": "left"})
    ruler.add([[{"LOWER": {"IN": ["you", "we", "i", "they", "he", "she"]}}, {"LOWER": "left"}],
               [{"LOWER": {"IN": ["just", "have", "has", "had", "was", "were"]}}, {"LOWER": "left"}]],
              {"POS": "VERB", "TAG": "VBD", "LEMMA": "leave"}, index=1)
    return ruler


def load_motion_pipeline(model: str):
    """The spaCy pipeline phrase extraction needs: tagger, parser (sentence starts), fixes, lemmatizer."""
    from syfis.motion.nlp import load_spacy

    nlp = load_spacy(model, disable=("ner",))
    add_motion_fixes(nlp)
    return nlp


def _category(verb: str, words: list[str]) -> str | None:
    if verb in STOP_VERBS:
        return "STOP"
    for w in words:
        if w == "left":
            return "LEFT"
        if w == "right":
            return "RIGHT"
    # "turn down the hallway" is a turn into it, not a staircase.
    vertical_words = words if verb not in TURN_VERBS else []
    if verb in UP_VERBS or any(w in ("up", "upstairs") for w in vertical_words):
        return "UP"
    if verb in DOWN_VERBS or any(w in ("down", "downstairs") for w in vertical_words):
        return "DOWN"
    if verb in TRAVEL_VERBS:
        return "FORWARD"
    return None


def phrase_category(phrase: str) -> str | None:
    """The category a normalised phrase belongs to by its words (None: not a motion phrase)."""
    words = phrase.split()
    return _category(words[0], words[1:]) if words else None


@dataclass(frozen=True)
class MotionPhrase:
    phrase: str
    verb: str
    category: str


def phrases_in_doc(doc) -> list[MotionPhrase]:
    """Every motion phrase of a parsed text, in text order."""
    out = []
    n = len(doc)
    for i, tok in enumerate(doc):
        if tok.pos_ != "VERB":
            continue
        verb = tok.lemma_.lower()
        if verb not in MOTION_VERBS:
            continue
        words: list[str] = []
        j = i + 1
        while j < n and len(words) < MAX_PHRASE_WORDS - 1:
            t = doc[j]
            low = t.lower_
            if low in _NEVER_IN_PHRASE:
                break
            if (low == "right" and not words and verb in STOP_VERBS and j + 1 < n
                    and doc[j + 1].pos_ in ("ADP", "ADV")):
                j += 1  # "stop right in front of": an intensifier, not a side
                continue
            if low in ("left", "right"):
                words.append(low)
                break  # what follows a side names the landmark ("turn left [at the stairs]")
            if low in DIRECTION_WORDS or (t.pos_ in ("ADP", "PART") and t.tag_ in ("IN", "RP", "TO")):
                words.append(t.lemma_.lower())
                j += 1
                continue
            # "take a left", "turn to your right": keep the determiner only when a side follows it.
            if (words in ([], ["to"]) and low in _BRIDGE_WORDS and j + 1 < n
                    and doc[j + 1].lower_ in ("left", "right")):
                words.extend([low, doc[j + 1].lower_])
            break
        else:
            # The chain hit its length cap: "walk slightly to [the left]" still ends on its side.
            if (words and words[-1] == "to" and j + 1 < n and doc[j].lower_ in _BRIDGE_WORDS
                    and doc[j + 1].lower_ in ("left", "right")):
                words.extend([doc[j].lower_, doc[j + 1].lower_])
        if not words and verb in NEEDS_COMPLEMENT:
            continue
        category = _category(verb, words)
        if category is not None:
            out.append(MotionPhrase(" ".join([verb, *words]), verb, category))
    return out


@dataclass
class Extraction:
    """Phrase counts over a corpus, with the category and head verb of each phrase."""

    counts: Counter
    categories: dict[str, str]
    verbs: dict[str, str]
    texts: int = 0

    def kept(self, min_count: int) -> dict[str, list[tuple[str, int]]]:
        """Phrases seen at least ``min_count`` times, per category, most frequent first, ties by phrase."""
        out: dict[str, list[tuple[str, int]]] = {c: [] for c in CATEGORIES}
        for phrase, count in self.counts.items():
            if count >= min_count:
                out[self.categories[phrase]].append((phrase, count))
        for c in out:
            out[c].sort(key=lambda pc: (-pc[1], pc[0]))
        return out


def extract_phrases(texts: Iterable[str], nlp, batch_size: int = 256,
                    progress: Callable[[int], None] | None = None) -> Extraction:
    """Count motion phrases in ``texts`` with ``nlp.pipe`` (``progress`` gets the number of texts done)."""
    counts: Counter = Counter()
    categories: dict[str, str] = {}
    verbs: dict[str, str] = {}
    done = 0
    for doc in nlp.pipe(texts, batch_size=batch_size):
        for mp in phrases_in_doc(doc):
            counts[mp.phrase] += 1
            categories[mp.phrase] = mp.category
            verbs[mp.phrase] = mp.verb
        done += 1
        if progress is not None:
            progress(done)
    return Extraction(counts, categories, verbs, done)
