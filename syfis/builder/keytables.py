"""Stage 2 of a build: the tables computed once per distinct key, which every shard reads.

- categories: the motion phrases and the category of every distinct move key (:mod:`.keyed`);
- landmarks: the landmark table of every view the landmark sets look at (detecting what it lacks);
- landmark sets: the sets of every distinct set key and why a key cannot make a row.

Each is a frozen dataclass, shared read-only by forked shard workers (:class:`.shards.ShardWork`).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from syfis.builder import selection
from syfis.builder.config import BuildConfig
from syfis.builder.keyed import OK, KeyedSets, keyed_sets, move_categories, views_of_keys
from syfis.builder.reports import Reports
from syfis.builder.verbs import PhraseIndex
from syfis.builder.world import GraphIndex
from syfis.io.hashing import sha256_file
from syfis.world.geometry import NUM_VIEWS

REASON_NO_PHRASES = "category_has_no_phrases"


@dataclass(frozen=True)
class Categories:
    """Motion phrases and the category of every distinct move key (a dense lookup table)."""

    phrases: PhraseIndex
    phrase_files: dict[str, str]  # file name -> sha256
    move_lut: np.ndarray  # category id at move key + 1 (slot 0 = STOP)

    def of(self, move_keys: np.ndarray) -> np.ndarray:
        return self.move_lut[move_keys + 1].astype(np.int64)


def _phrase_index(phrases_file: str | None, temperature: float | None = None) -> tuple[PhraseIndex, dict]:
    from syfis.motion import CATEGORIES, PhraseBook
    from syfis.motion.phrasebook import SUPPLEMENT_FILE, VERBS_FILE, default_vocab_dir
    from syfis.motion.spatial import SpatialVocab, spatial_file_beside

    book = PhraseBook.load(phrases_file)
    main = Path(phrases_file) if phrases_file else default_vocab_dir() / VERBS_FILE
    files = {main.name: sha256_file(main)}
    if (main.parent / SUPPLEMENT_FILE).is_file():
        files[SUPPLEMENT_FILE] = sha256_file(main.parent / SUPPLEMENT_FILE)
    spatial_file = spatial_file_beside(phrases_file)
    spatial = SpatialVocab.load(spatial_file)
    files[spatial_file.name] = sha256_file(spatial_file)  # which phrases fit which landmark decides rows
    # A build draws motion indicators: each phrase with its spatial indicator ("turn left towards").
    index = PhraseIndex.build(CATEGORIES, book.indicators, book.verb_of, spatial)
    weight = None if temperature is None else tempered_weights(book, index, temperature)
    return replace(index, standalone=_standalone(book, index), weight=weight), files


def tempered_weights(book, index: PhraseIndex, temperature: float) -> np.ndarray:
    """Per indicator of ``index``, count^T with count its R2R train count (PhraseBook.indicator_counts):
    the default rule draws p(phrase) ∝ count^T among the phrases that fit (docs/build.md, phrase draws)."""
    counts = {c: book.indicator_counts(c) for c in index.categories}
    cats = np.repeat(np.arange(len(index.categories)), index.count)
    raw = [counts[index.categories[c]][p] for c, p in zip(cats.tolist(), index.phrases, strict=True)]
    return np.asarray(raw, dtype=np.float64) ** float(temperature)


# Phrases that need their landmark although the dictionary adds the indicator ("step towards the door";
# "step" alone is not an instruction). Judged by hand on 100 rows (benchmarks/results/issue25/).
NOT_ALONE = frozenset({"step"})


def _standalone(book, index: PhraseIndex) -> tuple:
    """Per indicator, its most said phrase that had the indicator added ("turn left" + "towards"): a
    whole motion text on its own; None where every phrase of it ends in its own indicator ("walk past")."""
    best: dict[tuple[str, str], tuple[int, str]] = {}
    for category in index.categories:
        for phrase in book.phrases(category):
            said = book.indicator(phrase, category)
            if said != phrase and phrase not in NOT_ALONE:
                count = book.counts.get(phrase, 0)
                key = (category, said)
                if key not in best or (-count, phrase) < (-best[key][0], best[key][1]):
                    best[key] = (count, phrase)
    cats = np.repeat(np.arange(len(index.categories)), index.count)
    pairs = zip(cats.tolist(), index.phrases, strict=True)
    return tuple(best.get((index.categories[c], p), (0, None))[1] for c, p in pairs)


def categories_stage(config: BuildConfig, rule, index: GraphIndex, move_keys: np.ndarray,
                     reports: Reports) -> Categories:
    with reports.timed("categories") as r:
        temperature = config.phrase_temperature if config.landmark_rule == "default" else None
        phrases, files = _phrase_index(config.phrases, temperature)
        move_cat = move_categories(move_keys, index, rule, phrases.categories)
        r.inputs = r.outputs = len(move_keys)
        moves = move_keys >= 0
        lut = np.full(int(move_keys.max(initial=0)) + 2, -1, dtype=np.int8)
        lut[move_keys[moves] + 1] = move_cat[moves]
        lut[0] = phrases.category_id("STOP")
    return Categories(phrases, files, lut)


@dataclass(frozen=True)
class Landmarks:
    """The landmark lookup of the build and where it came from."""

    table: object  # syfis.landmarks.LandmarkTable (None once the landmark sets are built)
    table_path: Path
    detector_id: dict
    detection: dict  # counts of the detection run (views needed, cached, computed, skipped)


def landmarks_stage(config: BuildConfig, index: GraphIndex, set_keys: np.ndarray, reports: Reports,
                    say, progress: bool) -> Landmarks:
    """Look up (detecting what the table lacks) every view the landmark sets need."""
    from syfis.landmarks import LandmarkTable, detect, make_detector

    with reports.timed("landmarks") as r:
        views = views_of_keys(set_keys, index)
        extra: set = set()
        if config.landmark_rule == "default":  # the target's neighbours and the views that say the rooms
            extra = selection.extra_views(set_keys, index) - set(views)
            views = sorted(set(views) | extra)
        table_path = Path(config.landmark_table)
        detection: dict = {"needed": len(views)}
        if config.detector is None:
            table = LandmarkTable.read(table_path, only=views)
        else:
            kwargs = {**config.detector_options.detector_kwargs(), "table": table_path}
            if config.top_k is not None:
                kwargs["top_k"] = config.top_k
            detector = make_detector(config.detector, **kwargs)
            say(f"landmarks: {len(views):,} views needed, detector {detector.name}, table {table_path}")
            table, counts = detect(views, detector, table_path, progress=progress, only_views=True)
            detection = {**dict(counts), "examples": counts.examples}
        r.inputs, r.outputs = len(views), sum(1 for v in views if table.lookup(*v) is not None)
        if r.inputs != r.outputs:
            r.dropped = {"view_not_in_table": r.inputs - r.outputs}
        if config.detector is None and extra:
            _check_table_for_default_rule(table, table_path, extra, say)
    return Landmarks(table, table_path, dict(table.detector_id), detection)


def _check_table_for_default_rule(table, table_path: Path, extra: set, say) -> None:
    """A table made for the paper's rule holds only the target and candidate views: the default rule
    then sees no view beside a target and no room. Say so, and how to complete the table."""
    missing = sum(1 for v in extra if table.lookup(*v) is None)
    if missing * 2 <= len(extra):
        return
    name = table.detector_id.get("detector", "annotations")
    say(f"warning: the landmark table {table_path} lacks {missing:,} of the {len(extra):,} views the default "
        "landmark rule looks at besides the targets (the views beside them and the rooms' views): it was "
        f"made for --landmark-rule paper. Complete it with `syfis landmarks --detector {name} --all-views "
        f"--table {table_path}` (or build with --detector {name}, which detects what the table lacks), "
        "or build with --landmark-rule paper")


@dataclass(frozen=True)
class SetTables:
    """Landmark sets of every distinct key and the drop reason of each (0 = has a positive).

    Under the paper's rule the keys are set keys (viewpoint, target view); under the default rule they
    are select keys (:mod:`.selection`), and ``selection`` holds each key's tier.
    """

    keyed: KeyedSets
    reason_names: list[str]  # [OK, reasons of keyed sets..., REASON_NO_PHRASES]
    reason_code: np.ndarray  # per keyed row
    selection: selection.Selection | None = None

    def key_rows(self, steps) -> np.ndarray:
        if self.selection is None:
            return self.keyed.rows_of(steps.set_key)
        return self.keyed.rows_of(selection.select_keys(steps, self.selection.num_edges))


def _default_rule_sets(index: GraphIndex, set_keys: np.ndarray, move_keys: np.ndarray, landmarks: Landmarks,
                       phrases: PhraseIndex) -> selection.Selection:
    """The default rule: canonical labels, salience-ordered sets per (viewpoint, view), then the tiers."""
    vocab = selection.Vocabularies.load()
    lookup = selection.CanonicalLookup(landmarks.table.lookup, vocab.canon)
    base = keyed_sets(set_keys, index, lookup, "top1", vocab.canon.group, vocab.salience)
    edges = np.where(move_keys >= 0, move_keys // 2 // NUM_VIEWS, -1)  # Steps.move_key: (edge·36 + view)·2
    return selection.select(base, index, edges, lookup, vocab, phrases.category_id("UP"),
                            phrases.category_id("DOWN"))


def landmark_sets_stage(config: BuildConfig, index: GraphIndex, set_keys: np.ndarray, landmarks: Landmarks,
                        reports: Reports, move_keys: np.ndarray | None = None,
                        phrases: PhraseIndex | None = None) -> SetTables:
    if config.landmark_rule == "default":
        with reports.timed("landmark_sets") as r:
            chosen = _default_rule_sets(index, set_keys, move_keys, landmarks, phrases)
            r.inputs = r.outputs = len(chosen.keyed.keys)
        return SetTables(chosen.keyed, [OK, REASON_NO_PHRASES], np.zeros(len(chosen.keyed.keys), np.int64),
                         chosen)
    with reports.timed("landmark_sets") as r:
        keyed = keyed_sets(set_keys, index, landmarks.table.lookup, config.no_distinctive)
        reason_names = [OK] + sorted(set(keyed.reason) - {OK}) + [REASON_NO_PHRASES]
        code_of = {name: i for i, name in enumerate(reason_names)}
        reason_code = np.array([code_of[x] for x in keyed.reason], dtype=np.int64)
        r.inputs = len(keyed.keys)
        r.outputs = int((reason_code == 0).sum())
        r.dropped = dict(sorted(Counter(x for x in keyed.reason if x != OK).items()))
    return SetTables(keyed, reason_names, reason_code)
