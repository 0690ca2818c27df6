"""The motion-phrase dictionary (``vocab/motion_verbs.json`` + curated supplement) and seeded draws."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from syfis.errors import DataError, SyfisError
from syfis.io.jsonio import read_json
from syfis.io.resources import vocab_dir
from syfis.motion.phrasing import check_spatial, derive_spatial, indicator
from syfis.motion.rules import CATEGORIES

VERBS_FILE = "motion_verbs.json"
SUPPLEMENT_FILE = "motion_supplement.json"
SCHEMA = "syfis.motion_verbs/1"


def default_vocab_dir() -> Path:
    return vocab_dir()


@dataclass
class PhraseBook:
    """Motion phrases per category, with the head verb of each phrase and where they came from."""

    by_category: dict[str, list[str]]
    verbs: dict[str, str]
    counts: dict[str, int] = field(default_factory=dict)
    source: dict = field(default_factory=dict)
    # phrase -> its spatial indicator ("towards", "of", ""); see syfis.motion.phrasing.
    spatial: dict[str, str] = field(default_factory=dict)

    @classmethod
    def load(cls, path: str | Path | None = None, supplement: str | Path | None = None) -> PhraseBook:
        """Read a dictionary file and the supplement beside it (the repo's ``vocab/`` by default)."""
        path = Path(path) if path is not None else default_vocab_dir() / VERBS_FILE
        if not path.is_file():
            raise DataError(path, "", "motion dictionary not found",
                            "build it with `syfis vocab motion --out vocab/motion_verbs.json`")
        supplement = Path(supplement) if supplement is not None else path.parent / SUPPLEMENT_FILE
        by_category: dict[str, set[str]] = {c: set() for c in CATEGORIES}
        verbs: dict[str, str] = {}
        counts: dict[str, int] = {}
        spatial: dict[str, str] = {}
        data = read_json(path)
        _merge(path, data, by_category, verbs, counts, spatial)
        source = dict(data.get("source", {})) if isinstance(data, dict) else {}
        if supplement.is_file():
            _merge(supplement, read_json(supplement), by_category, verbs, counts, spatial)
            source["supplement"] = supplement.name
        return cls({c: sorted(ps) for c, ps in by_category.items()}, verbs, counts, source, spatial)

    def phrases(self, category: str) -> list[str]:
        if category not in self.by_category:
            raise SyfisError(f"unknown motion category {category!r}: expected one of {', '.join(CATEGORIES)}")
        return self.by_category[category]

    def verb_of(self, phrase: str) -> str:
        """The head verb of a phrase or of an indicator (:meth:`indicators`)."""
        return self.verbs.get(phrase) or phrase.split()[0]

    def indicator(self, phrase: str, category: str) -> str:
        """The phrase with its spatial indicator ("turn left towards"): what precedes the landmark."""
        if phrase in self.spatial:
            return indicator(phrase, self.spatial[phrase])
        spatial = derive_spatial(phrase, category).spatial  # a file without the field: the rule's choice
        return indicator(phrase, spatial or "")

    def indicators(self, category: str) -> list[str]:
        """The sorted distinct indicators of a category: the motion texts a build draws from."""
        return sorted({self.indicator(p, category) for p in self.phrases(category)})

    def indicator_counts(self, category: str) -> dict[str, int]:
        """Per indicator of a category, the R2R train count of its phrases summed: how often R2R says it.

        A phrase without a count (the curated supplement) counts as the category's rarest counted phrase
        (1 when none is counted): known to be said, not how often."""
        phrases = self.phrases(category)
        floor = max(min((self.counts[p] for p in phrases if p in self.counts), default=1), 1)
        out: dict[str, int] = {}
        for p in phrases:
            said = self.indicator(p, category)
            out[said] = out.get(said, 0) + max(self.counts.get(p, floor), 1)
        return out

    def distinct_verbs(self, category: str) -> list[str]:
        return sorted({self.verb_of(p) for p in self.phrases(category)})


def _merge(file: Path, data: object, by_category: dict[str, set[str]], verbs: dict[str, str],
           counts: dict[str, int], spatial: dict[str, str]) -> None:
    if not isinstance(data, dict) or not isinstance(data.get("categories"), dict):
        raise DataError(file, "", "expected an object with a 'categories' mapping",
                        "rebuild it with `syfis vocab motion`")
    for category, entries in data["categories"].items():
        if category not in by_category:
            raise DataError(file, f"category {category}", f"unknown category; expected one of {CATEGORIES}")
        if not isinstance(entries, list):
            raise DataError(file, f"category {category}", "expected a list of phrase entries")
        for k, entry in enumerate(entries):
            phrase = entry.get("phrase") if isinstance(entry, dict) else entry
            if not isinstance(phrase, str) or not phrase.strip():
                raise DataError(file, f"category {category} entry {k}", "phrase must be a non-empty string")
            phrase = " ".join(phrase.lower().split())
            by_category[category].add(phrase)
            if isinstance(entry, dict):
                if isinstance(entry.get("verb"), str):
                    verbs[phrase] = entry["verb"]
                if isinstance(entry.get("count"), int):
                    counts[phrase] = counts.get(phrase, 0) + entry["count"]
                if "spatial" in entry:
                    spatial[phrase] = check_spatial(entry["spatial"], file, f"category {category} entry {k}")

