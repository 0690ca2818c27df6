"""How a motion phrase meets its landmark: the spatial indicator between them (VLN-Trans §3.1).

The paper's sub-instruction is motion indicator + spatial indicator + landmark, "turn left to the
kitchen" (after Dan et al.'s Spatial Configurations). Mined phrases differ in what they still need:
"walk past" already ends in its spatial indicator ("walk past the sofa"), "enter" takes the landmark
as its object ("enter the kitchen"), "turn left" and "stop" need one ("turn left towards the sofa",
"stop next to the bed"), "stop to the left" needs "of". Each phrase of ``vocab/motion_verbs.json``
carries its indicator as the field ``spatial`` (data, read by the builder); :func:`derive_spatial` is
the rule ``syfis vocab motion`` starts from, and ``vocab/motion_curation.json`` holds the hand-made
corrections (drops with a reason, overrides) that a regenerated file keeps.

The article is not part of the phrase: every landmark label is a bare common noun ("sofa",
"living room"), so the build's template adds it ("{verb} the {landmark}").
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from syfis.errors import DataError

CURATION_FILE = "motion_curation.json"
CURATION_SCHEMA = "syfis.motion_curation/1"

# Final words that already are a spatial indicator: the landmark follows directly.
PREPOSITIONS = frozenset({
    "to", "into", "onto", "in", "past", "through", "towards", "toward", "at", "on", "by", "near", "behind",
    "across", "along", "alongside", "around", "under", "over", "beside", "before", "after", "inside",
    "outside", "from", "off",
})
# FORWARD verbs whose object is the landmark itself ("enter the kitchen", "pass the sofa").
TRANSITIVE_VERBS = frozenset({"enter", "exit", "leave", "pass", "reach", "cross", "follow", "approach"})
TOWARDS = "towards"
STOP_SPATIAL = "next to"  # "stop next to the bed": where the agent ends up, beside the landmark


@dataclass(frozen=True)
class Phrasing:
    """What a phrase needs before its landmark; ``spatial`` None means the phrase is dropped (``reason``)."""

    spatial: str | None
    reason: str = ""


def derive_spatial(phrase: str, category: str) -> Phrasing:
    """The rule-derived spatial indicator of a normalised phrase of ``category`` (or why to drop it)."""
    words = phrase.split()
    if not words:
        return Phrasing(None, "empty phrase")
    last = words[-1]
    if "between" in words:
        return Phrasing(None, "'between' needs two landmarks; a sub-instruction names one")
    if category != "STOP" and last == "in":
        return Phrasing(None, "'in' as a particle reads as a place ('walk in the kitchen'); 'into' is kept")
    if last in ("left", "right"):
        if category == "STOP":
            if len(words) >= 2 and words[-2] in ("the", "your"):
                return Phrasing("of")  # "stop to the left of the bed"
            return Phrasing(None, f"'{last}' is an intensifier here ('stop right at'), not a side")
        return Phrasing(TOWARDS)
    if last in PREPOSITIONS:
        return Phrasing("")
    if last == "out":
        return Phrasing("of")  # "walk out of the room"
    if len(words) == 1 and category == "FORWARD" and last in TRANSITIVE_VERBS:
        return Phrasing("")
    if category == "STOP":
        return Phrasing(STOP_SPATIAL)
    return Phrasing(TOWARDS)


def indicator(phrase: str, spatial: str) -> str:
    """The phrase with its spatial indicator: the text that precedes the landmark's article."""
    return f"{phrase} {spatial}" if spatial else phrase


def check_spatial(value: object, file: Path | str, where: str) -> str:
    """A ``spatial`` field as read from a file: lowercase words, or "" for none."""
    if not isinstance(value, str) or value != " ".join(value.split()) or value != value.lower() \
            or not all(w.isalpha() for w in value.split()):
        raise DataError(file, where, f"'spatial' must be lowercase words or \"\", got {value!r}",
                        "e.g. \"towards\", \"next to\", \"of\" or \"\" when the phrase ends in one")
    return value


@dataclass(frozen=True)
class Curation:
    """Hand-made corrections to the rule: phrases to drop (with why) and spatial overrides."""

    drop: dict[str, str]
    spatial: dict[str, str]

    @classmethod
    def empty(cls) -> Curation:
        return cls({}, {})

    @classmethod
    def read(cls, path: str | Path) -> Curation:
        from syfis.io.jsonio import read_json

        path = Path(path)
        if not path.is_file():
            raise DataError(path, "", "motion curation file not found",
                            f"pass --curation FILE, or restore vocab/{CURATION_FILE}")
        data = read_json(path)
        if not isinstance(data, dict) or data.get("schema") != CURATION_SCHEMA:
            raise DataError(path, "", f"expected an object with \"schema\": \"{CURATION_SCHEMA}\"")
        drop, spatial = data.get("drop", {}), data.get("spatial", {})
        if not isinstance(drop, dict) or not all(isinstance(v, str) and v for v in drop.values()):
            raise DataError(path, "drop", "expected a mapping phrase -> reason (a non-empty string)")
        if not isinstance(spatial, dict):
            raise DataError(path, "spatial", "expected a mapping phrase -> spatial indicator")
        checked = {p: check_spatial(v, path, f"spatial[{p!r}]") for p, v in spatial.items()}
        both = sorted(set(drop) & set(checked))
        if both:
            raise DataError(path, "", f"phrases both dropped and given a spatial indicator: {both}")
        return cls(dict(drop), checked)

    def apply(self, phrase: str, category: str) -> Phrasing:
        if phrase in self.drop:
            return Phrasing(None, self.drop[phrase])
        if phrase in self.spatial:
            return Phrasing(self.spatial[phrase])
        return derive_spatial(phrase, category)


def phrase_entries(entries: list[dict], category: str, curation: Curation) -> tuple[list[dict], list[dict]]:
    """Mined entries (order kept) with their ``spatial`` field, and the dropped ones with a reason.

    Two phrases must not read the same: bare "walk" would read "walk towards", which is a phrase of its own.
    Of phrases that read alike, the one that says it literally is kept, else the first (most frequent).
    """
    decided = [(entry, curation.apply(entry["phrase"], category)) for entry in entries]
    owner: dict[str, str] = {}
    for entry, phrasing in decided:
        if phrasing.spatial is None:
            continue
        text = indicator(entry["phrase"], phrasing.spatial)
        if text == entry["phrase"] or text not in owner:
            owner[text] = entry["phrase"]
    kept: list[dict] = []
    dropped: list[dict] = []
    for entry, phrasing in decided:
        if phrasing.spatial is None:
            dropped.append({**entry, "reason": phrasing.reason})
            continue
        text = indicator(entry["phrase"], phrasing.spatial)
        if owner[text] != entry["phrase"]:
            dropped.append({**entry, "reason": f"reads as '{text}', as the phrase '{owner[text]}' does"})
            continue
        kept.append({**entry, "spatial": phrasing.spatial})
    return kept, dropped
