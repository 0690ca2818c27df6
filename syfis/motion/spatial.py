"""Which spatial word fits which landmark: "into the kitchen", "through the doorway", "past the chair".

A motion indicator meets its landmark through one *relation*: the preposition it ends in ("walk into",
"go through", "stop next to", "walk out of", "turn left towards") or, for a transitive verb, the verb
itself ("enter the kitchen", "pass the sofa"). :func:`relation` reads it off the indicator's text.

``vocab/landmark_spatial.json`` (rebuilt by ``syfis vocab spatial`` from R2R train, see
:mod:`syfis.motion.spatial_vocab`) lists the relations people use before each landmark noun and the
relations each *kind* of landmark takes (room or area, opening, surface, object);
``vocab/landmark_spatial_curation.json`` holds the hand-made part (kinds, defaults, drops).
:class:`SpatialVocab` answers, for a landmark label of any detector, which relations fit it: the
label's noun (compound first, then its head noun) and its kind; a noun the file does not know is an
object. A verb of passage ("exit to", "enter through") fits no object whatever its preposition.
Relations in :data:`OBJECT_SAFE` ("towards", "past", "to", "near", …) fit any object; the build
falls back to them when no phrase of a category fits a landmark.

This module is pure Python (no spaCy): ``syfis build`` reads the committed file.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from syfis.errors import DataError

SPATIAL_FILE = "landmark_spatial.json"
SPATIAL_CURATION_FILE = "landmark_spatial_curation.json"
SPATIAL_SCHEMA = "syfis.landmark_spatial/1"
SPATIAL_CURATION_SCHEMA = "syfis.landmark_spatial_curation/1"
KINDS = ("room", "opening", "surface", "object")
DEFAULT_KIND = "object"

# Relations of several words, longest first; the text ends in one of these, the relation is that.
MULTI_WORD = ("in front of", "next to", "out of", "away from", "left of", "right of")
# Spellings of one relation.
SYNONYMS = {"toward": "towards", "onwards": "towards"}
# Relations that suit any object, a chair as well as a picture: where the agent goes or ends, not how it
# gets in or onto it. Rooms take only some ("stop next to the kitchen" is odd). The build falls back to
# these when no phrase of a category fits a landmark.
OBJECT_SAFE = frozenset({
    "towards", "to", "past", "near", "by", "next to", "beside", "at", "in front of", "left of", "right of",
    "away from", "reach", "pass", "approach",
})
# Verbs of passage say that the landmark is a place one goes in or out of: "exit to the counter" and "enter
# through the chair" do not fit an object, whatever their preposition.
PASSAGE_VERBS = frozenset({"enter", "exit", "leave"})


def needs_a_place(indicator: str) -> bool:
    """Whether the indicator's verb is one of passage (it then fits no object, see :data:`PASSAGE_VERBS`)."""
    words = indicator.lower().split()
    return bool(words) and words[0] in PASSAGE_VERBS


def relation(indicator: str) -> str:
    """The relation between an indicator and its landmark: its final preposition(s), or its verb.

    >>> relation("walk straight into"), relation("stop to the left of"), relation("enter")
    ('into', 'left of', 'enter')
    """
    words = indicator.lower().split()
    if not words:
        raise ValueError("an empty indicator has no relation")
    text = " ".join(words)
    for multi in MULTI_WORD:
        if text.endswith(" " + multi) and len(words) > len(multi.split()):
            return multi
    if len(words) == 1:
        return words[0]  # a transitive verb whose object is the landmark ("enter the kitchen")
    return SYNONYMS.get(words[-1], words[-1])


def normalise_relation(word: str) -> str:
    return SYNONYMS.get(word, word)


_SPLIT = re.compile(r"\s*(?:/|\bw/|\bwith\b|\bof\b|\bbehind\b|\bfor\b|\bon\b|\bin\b|\bnear\b|,|\()\s*")


def label_nouns(label: str) -> tuple[str, str]:
    """The compound and the head noun a landmark label names: "kitchen counter" -> ("kitchen counter",
    "counter"); "shelf with jars" -> ("shelf", "shelf"); "stairs behind" -> ("stairs", "stairs")."""
    text = " ".join(label.lower().replace("_", " ").split())
    first = _SPLIT.split(text, maxsplit=1)[0].strip() or text
    words = [w for w in re.findall(r"[a-z]+", first)]
    if not words:
        return text, text
    return " ".join(words), words[-1]


def singular_forms(word: str) -> list[str]:
    """``word`` and the singulars it may be the plural of ("stairs" -> stair, "benches" -> bench)."""
    out = [word]
    if word.endswith("ies") and len(word) > 4:
        out.append(word[:-3] + "y")
    if word.endswith("es") and len(word) > 3:
        out.append(word[:-2])
    if word.endswith("s") and not word.endswith("ss") and len(word) > 2:
        out.append(word[:-1])
    return out


@dataclass(frozen=True)
class SpatialVocab:
    """The relations that fit each landmark noun, read from ``vocab/landmark_spatial.json``."""

    fits_of: dict[str, frozenset[str]]  # noun or compound -> the relations that fit it (besides OBJECT_SAFE)
    kind_of: dict[str, str]  # noun or compound -> its kind
    kinds: dict[str, frozenset[str]]  # kind -> the relations of a noun of that kind R2R rarely names
    source: dict

    def noun_of(self, label: str) -> str | None:
        """The noun of the file that names ``label``: its compound, else its head noun (plurals too)."""
        compound, head = label_nouns(label)
        for candidate in dict.fromkeys((compound, head)):
            words = candidate.split()
            for form in singular_forms(words[-1]):
                name = " ".join([*words[:-1], form])
                if name in self.fits_of:
                    return name
        return None

    def kind(self, label: str) -> str:
        noun = self.noun_of(label)
        return self.kind_of[noun] if noun is not None else DEFAULT_KIND

    def fitting(self, label: str) -> frozenset[str]:
        """Every relation that fits the landmark ``label``: its noun's, or an object's when the file does
        not know the noun."""
        noun = self.noun_of(label)
        return self.fits_of[noun] if noun is not None else self.kinds[DEFAULT_KIND]

    def fits(self, indicator: str, label: str) -> bool:
        """Whether the indicator's relation fits ``label``, and its verb too (no passage into an object)."""
        if needs_a_place(indicator) and self.kind(label) == DEFAULT_KIND:
            return False
        return relation(indicator) in self.fitting(label)

    @classmethod
    def from_doc(cls, doc: object, file: Path | str = SPATIAL_FILE) -> SpatialVocab:
        if not isinstance(doc, dict) or doc.get("schema") != SPATIAL_SCHEMA:
            raise DataError(file, "", f"expected an object with \"schema\": \"{SPATIAL_SCHEMA}\"",
                            "rebuild it with `syfis vocab spatial`")
        kinds_raw, nouns_raw = doc.get("kinds"), doc.get("nouns")
        if not isinstance(kinds_raw, dict) or sorted(kinds_raw) != sorted(KINDS):
            raise DataError(file, "kinds", f"expected the kinds {', '.join(KINDS)}")
        if not isinstance(nouns_raw, dict):
            raise DataError(file, "nouns", "expected a mapping noun -> {kind, relations}")
        kinds = {k: frozenset(_words(v, file, f"kinds.{k}")) for k, v in kinds_raw.items()}
        fits_of: dict[str, frozenset[str]] = {}
        kind_of: dict[str, str] = {}
        for noun, entry in nouns_raw.items():
            if not isinstance(entry, dict) or entry.get("kind") not in KINDS:
                raise DataError(file, f"nouns.{noun}", f"expected a kind among {KINDS} and a list 'fits'",
                                "rebuild the file with `syfis vocab spatial`")
            kind_of[noun] = entry["kind"]
            fits_of[noun] = frozenset(_words(entry.get("fits"), file, f"nouns.{noun}.fits"))
        return cls(fits_of, kind_of, kinds, dict(doc.get("source", {})))

    @classmethod
    def load(cls, path: str | Path) -> SpatialVocab:
        from syfis.io.jsonio import read_json

        path = Path(path)
        if not path.is_file():
            raise DataError(path, "", "landmark spatial vocabulary not found",
                            f"rebuild it with `syfis vocab spatial --out vocab/{SPATIAL_FILE}`")
        return cls.from_doc(read_json(path), path)


def spatial_file_beside(phrases_file: str | Path | None) -> Path:
    """The spatial vocabulary a build with ``--phrases FILE`` uses: the one beside FILE, else the repo's."""
    from syfis.io.resources import vocab_dir

    if phrases_file is not None:
        beside = Path(phrases_file).parent / SPATIAL_FILE
        if beside.is_file():
            return beside
    return vocab_dir() / SPATIAL_FILE


def _words(value: object, file: Path | str, where: str) -> Iterable[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) and v == v.lower().strip() and v
                                              for v in value):
        raise DataError(file, where, "expected a list of lowercase relations, e.g. [\"into\", \"next to\"]")
    return value
