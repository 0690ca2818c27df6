"""Building ``vocab/motion_verbs.json`` from an R2R-schema instruction file."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from syfis.errors import DataError
from syfis.io.atomicfile import write_text_atomic
from syfis.io.hashing import sha256_file
from syfis.motion.extract import extract_phrases, load_motion_pipeline
from syfis.motion.phrasebook import SCHEMA, default_vocab_dir
from syfis.motion.phrasing import CURATION_FILE, Curation, phrase_entries
from syfis.motion.rules import CATEGORIES
from syfis.world.episodes import read_episodes

# Category sizes of the paper's dictionary (VLN-Trans, §3.2), for comparison.
PAPER_SIZES = {"FORWARD": 131, "LEFT": 28, "RIGHT": 23, "UP": 11, "DOWN": 11, "STOP": 26}
DEFAULT_MIN_COUNT = 5


def read_instructions(path: str | Path) -> list[str]:
    """All non-empty instructions of an R2R-schema file, in file order."""
    path = Path(path)
    episodes = read_episodes(path)
    texts = [s for ep in episodes for s in ep.instructions if s.strip()]
    if not texts:
        raise DataError(path, "", "the file holds no instructions to extract motion phrases from",
                        "pass an R2R-schema file with non-empty 'instructions', e.g. r2r/R2R_train.json")
    return texts


def build_motion_vocab(instruction_file: str | Path, model: str | None, min_count: int = DEFAULT_MIN_COUNT,
                       batch_size: int = 256, on_start: Callable[[int], None] | None = None,
                       progress: Callable[[int], None] | None = None,
                       curation: str | Path | None = None) -> dict:
    """The dictionary document: phrases with counts and spatial indicators per category, and what made them.

    ``curation`` is the hand-made corrections file (default ``vocab/motion_curation.json``); phrases it or
    the rule drop are listed under ``dropped`` with the reason. ``on_start`` gets the number of
    instructions before parsing starts; ``progress`` the number done.
    """
    from syfis.motion.nlp import pipeline_provenance, resolve_spacy_model

    if min_count < 1:
        raise DataError(instruction_file, "", f"--min-count must be at least 1, got {min_count}")
    path = Path(instruction_file)
    curation_path = Path(curation) if curation is not None else default_vocab_dir() / CURATION_FILE
    corrections = Curation.read(curation_path)
    texts = read_instructions(path)
    model = resolve_spacy_model(model)
    nlp = load_motion_pipeline(model)
    if on_start is not None:
        on_start(len(texts))
    extraction = extract_phrases(texts, nlp, batch_size=batch_size, progress=progress)
    kept = extraction.kept(min_count)
    phrased = {c: phrase_entries([{"phrase": p, "verb": extraction.verbs[p], "count": n} for p, n in kept[c]],
                                 c, corrections) for c in CATEGORIES}
    return {
        "schema": SCHEMA,
        "source": {
            "file": path.name,
            "sha256": sha256_file(path),
            "instructions": extraction.texts,
            **pipeline_provenance(nlp, model),
            "min_count": min_count,
            "phrases_seen": len(extraction.counts),
            "curation": {"file": curation_path.name, "sha256": sha256_file(curation_path)},
        },
        "categories": {c: phrased[c][0] for c in CATEGORIES},
        "dropped": {c: phrased[c][1] for c in CATEGORIES},
    }


def dumps_vocab(doc: dict) -> str:
    """JSON with one phrase entry per line, so rebuilds diff line by line."""
    lines = ["{"]
    for key, value in doc.items():
        if key not in _PER_CATEGORY:
            lines.append(f"  {json.dumps(key)}: {json.dumps(value, ensure_ascii=False, sort_keys=True)},")
    blocks = [key for key in _PER_CATEGORY if key in doc]
    for bi, key in enumerate(blocks):
        lines.append(f"  {json.dumps(key)}: {{")
        cats = list(doc[key].items())
        for ci, (category, entries) in enumerate(cats):
            lines.append(f"    {json.dumps(category)}: [")
            for ei, entry in enumerate(entries):
                comma = "," if ei < len(entries) - 1 else ""
                lines.append(f"      {json.dumps(entry, ensure_ascii=False)}{comma}")
            lines.append("    ]" + ("," if ci < len(cats) - 1 else ""))
        lines.append("  }" + ("," if bi < len(blocks) - 1 else ""))
    lines.append("}")
    return "\n".join(lines) + "\n"


# Mappings category -> entries, written one entry per line at the end of the file.
_PER_CATEGORY = ("categories", "dropped")


def write_json_atomic(doc: dict, out: str | Path) -> Path:
    return write_text_atomic(dumps_vocab(doc), out)


def size_comparison(doc: dict, supplement: dict | None = None) -> list[tuple[str, int, int, int, int]]:
    """Rows (category, extracted, supplement, distinct verbs in both, paper size)."""
    rows = []
    for c in CATEGORIES:
        entries = doc["categories"].get(c, [])
        extra = (supplement or {}).get("categories", {}).get(c, [])
        phrases = {e["phrase"] for e in entries}
        extra = [e for e in extra if e["phrase"] not in phrases]
        verbs = {e["verb"] for e in entries} | {e.get("verb", e["phrase"].split()[0]) for e in extra}
        rows.append((c, len(entries), len(extra), len(verbs), PAPER_SIZES[c]))
    return rows
