"""The dataset's Arrow schema and the columnar construction of a chunk of rows.

No string is built per row: every string column (also inside lists and structs) is a dictionary
array — numpy codes over a small dictionary (viewpoint names, labels, phrases, or the chunk's distinct
rendered "phrase + landmark" texts) — and list columns are index arithmetic on per-key flat arrays.
The Parquet writer stores those codes as its dictionary pages; readers get :data:`SCHEMA`'s plain types.
"""

from __future__ import annotations

import string
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from syfis.builder.assembly import NegativeDraws, VerbDraws
from syfis.builder.fit import PhraseFit
from syfis.builder.keyed import KeyedSets
from syfis.builder.selection import MOTION_ONLY_LABEL, STAIRS_LABEL, TIERS
from syfis.builder.steps import Steps, elevation_deg, rel_heading_deg
from syfis.builder.trajectories import Trajectories
from syfis.builder.verbs import PhraseIndex
from syfis.builder.world import GraphIndex

# The schema lives with the rest of the format; re-exported here for code written against this module.
from syfis.dataset import NEGATIVE_TYPE, SCHEMA, SCHEMA_VERSION, SCHEMA_WITH_TIER, TIER_COLUMN  # noqa: F401
from syfis.errors import SyfisError


@dataclass(frozen=True)
class Template:
    """A sub-instruction template with ``{verb}`` and ``{landmark}`` fields, e.g. ``"{verb} {landmark}"``."""

    text: str
    parts: tuple[tuple[str, str], ...]  # ("lit", text) | ("field", name)

    @classmethod
    def parse(cls, text: str) -> Template:
        parts: list[tuple[str, str]] = []
        try:
            parsed = list(string.Formatter().parse(text))
        except ValueError as e:
            raise SyfisError(f"template {text!r} is not a valid format string: {e}") from None
        fields = set()
        for literal, name, spec, conv in parsed:
            if literal:
                parts.append(("lit", literal))
            if name is None:
                continue
            if name not in ("verb", "landmark") or spec or conv:
                raise SyfisError(
                    f"template {text!r}: only plain {{verb}} and {{landmark}} fields are allowed, "
                    f"found {{{name}{'!' + conv if conv else ''}{':' + spec if spec else ''}}}"
                )
            parts.append(("field", name))
            fields.add(name)
        if "landmark" not in fields:
            raise SyfisError(
                f'template {text!r} has no {{landmark}} field, e.g. --template "{{verb}} {{landmark}}"'
            )
        return cls(text, tuple(parts))

    def render(self, verbs: pa.Array, landmarks: pa.Array) -> pa.Array:
        """Element-wise fill of the template; null where the verb or the landmark is null."""
        pieces = [
            pa.scalar(v, pa.string()) if kind == "lit" else (verbs if v == "verb" else landmarks)
            for kind, v in self.parts
        ]
        if len(pieces) == 1:
            pieces = [pieces[0], pa.scalar("", pa.string())]
        return pc.binary_join_element_wise(*pieces, "")


def _dictionary_type(t: pa.DataType) -> pa.DataType:
    """``t`` with every string (also inside lists and structs) as dictionary<int32, string>."""
    if pa.types.is_string(t):
        return pa.dictionary(pa.int32(), pa.string())
    if pa.types.is_list(t):
        return pa.list_(_dictionary_type(t.value_type))
    if pa.types.is_struct(t):
        return pa.struct([pa.field(f.name, _dictionary_type(f.type)) for f in t])
    return t


# What the writer is given: the same columns, strings as dictionary arrays. Parquet has no dictionary
# *type* (only dictionary *encoding*), and the files are written without the Arrow schema, so readers
# get :data:`SCHEMA` back — while the writer stores our codes directly instead of hashing millions of
# strings, and no string is materialised per row.
WRITE_SCHEMA = pa.schema([pa.field(f.name, _dictionary_type(f.type)) for f in SCHEMA])
WRITE_SCHEMA_WITH_TIER = pa.schema([pa.field(f.name, _dictionary_type(f.type)) for f in SCHEMA_WITH_TIER])


def dictionary_array(codes: np.ndarray, dictionary: pa.Array, null: np.ndarray | None = None) -> pa.Array:
    """A DictionaryArray of ``codes`` (−1 or ``null`` = null) over the entries it uses.

    Unused entries are dropped (order kept) so that each row group's dictionary page holds only
    what the chunk needs — a chunk of a small split must not carry all 10 k viewpoint names.
    """
    codes = np.asarray(codes, dtype=np.int64)
    missing = codes < 0 if null is None else (codes < 0) | null
    used = np.zeros(len(dictionary) + 1, dtype=bool)
    used[np.where(missing, len(dictionary), codes)] = True
    used = used[:-1]
    remap = np.cumsum(used, dtype=np.int32) - 1
    compact = remap[np.maximum(codes, 0)]
    indices = pa.array(compact, pa.int32(), mask=missing if missing.any() else None)
    return pa.DictionaryArray.from_arrays(indices, dictionary.take(pa.array(np.flatnonzero(used))))


def gather_lists(
    key_start: np.ndarray, key_length: np.ndarray, rows: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """For per-key lists (``key_start``/``key_length`` into flat value arrays): the offsets of the
    rows' lists and the flat positions of their elements — a list column by indexing flat arrays."""
    rows = np.asarray(rows, dtype=np.int64)
    starts = key_start[rows]
    lengths = key_length[rows]
    out = np.zeros(len(rows) + 1, dtype=np.int64)
    np.cumsum(lengths, out=out[1:])
    flat = np.repeat(starts - out[:-1], lengths) + np.arange(out[-1], dtype=np.int64)
    return out, flat


def _list_array(offsets: np.ndarray, values: pa.Array, null: np.ndarray | None = None) -> pa.Array:
    mask = pa.array(null) if null is not None and null.any() else None
    return pa.ListArray.from_arrays(pa.array(offsets.astype(np.int32)), values, mask=mask)


KEYED_LIST_COLUMNS = ("distinctive", "hard", "easy", "target_labels", "target_scores")


class KeyedList:
    """A per-key list column (e.g. ``hard`` per set key) as offsets + flat codes into a dictionary.

    Built once per build; a chunk's column is then a numpy gather, not an Arrow ``take`` of strings.
    """

    def __init__(self, column: pa.Array) -> None:
        column = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
        self.null = np.asarray(column.is_null().to_numpy(zero_copy_only=False), dtype=bool)
        offsets = np.asarray(column.offsets.to_numpy(), dtype=np.int64)
        self.start = offsets[:-1] - offsets[0]
        self.length = np.diff(offsets)
        # ``values`` (not ``flatten()``) so that ``start`` indexes them even past a null slot's range.
        values = column.values.slice(offsets[0], offsets[-1] - offsets[0])
        if pa.types.is_string(values.type):
            encoded = values.dictionary_encode()
            self.dictionary: pa.Array | None = encoded.dictionary
            self.codes = encoded.indices.to_numpy(zero_copy_only=False).astype(np.int64)
        else:
            self.dictionary = None
            self.codes = values.to_numpy(zero_copy_only=False)

    def take(self, rows: np.ndarray) -> pa.Array:
        offsets, flat = gather_lists(self.start, self.length, rows)
        if self.dictionary is None:
            values = pa.array(self.codes[flat])
        else:
            values = dictionary_array(self.codes[flat], self.dictionary)
        return _list_array(offsets, values, self.null[rows])


class Dictionaries:
    """What row columns are built from: small Arrow dictionaries and per-key flat arrays, once per build."""

    def __init__(self, index: GraphIndex, phrases: PhraseIndex, labels: list[str], keyed: KeyedSets) -> None:
        self.vp_names = pa.array(index.vp_names, pa.string())
        self.scans = pa.array(index.scans, pa.string())
        self.vp_scan = index.vp_scan
        self.cand_start, self.cand_count = index.cand_start, index.cand_count
        self.cand_dst = index.edge_dst
        self.cand_view = index.edge_view.astype(np.int8)
        self.phrases = pa.array(phrases.phrases, pa.string())
        self.verbs = pa.array(phrases.verbs, pa.string())
        self.categories = pa.array(phrases.categories, pa.string())
        self.labels = pa.array(labels, pa.string())
        self.kinds = pa.array(["easy", "hard"], pa.string())
        self.keyed = {name: KeyedList(keyed.columns[name]) for name in KEYED_LIST_COLUMNS}
        # The default rule: a motion-only row (empty landmark) says its phrase alone ("turn left"), and
        # stairs climbed are said with the phrase's verb alone ("go up the stairs", not "go up towards").
        self.motion_only = labels.index(MOTION_ONLY_LABEL) if MOTION_ONLY_LABEL in labels else -1
        self.stairs = labels.index(STAIRS_LABEL) if self.motion_only >= 0 and STAIRS_LABEL in labels else -1
        alone = [x if x is not None else p for x, p in zip(phrases.standalone, phrases.phrases, strict=True)]
        self.alone = pa.array(alone or list(phrases.phrases), pa.string())
        self.climbs = climbing_phrases(phrases)
        only = {MOTION_ONLY_LABEL: np.array([x is not None for x in phrases.standalone], dtype=bool),
                STAIRS_LABEL: self.climbs} if self.motion_only >= 0 and phrases.standalone else None
        # Which phrases each landmark label may take, per category (the draws of syfis.builder.assembly).
        self.fit = PhraseFit.build(phrases, labels, phrases.spatial, only)

    def says_alone(self, verb: np.ndarray, label: np.ndarray) -> np.ndarray:
        """Rows (phrase, label) whose phrase is said in its standalone form (see above)."""
        if self.motion_only < 0:
            return np.zeros(len(verb), dtype=bool)
        climbs = self.climbs[np.maximum(verb, 0)] if len(self.climbs) else np.zeros(len(verb), dtype=bool)
        return (verb >= 0) & ((label == self.motion_only) | ((label == self.stairs) & climbs))


def climbing_phrases(phrases: PhraseIndex) -> np.ndarray:
    """UP and DOWN phrases whose standalone form takes "the stairs" as its object ("go up", "descend";
    not "go upstairs")."""
    category_of = np.repeat(np.array(phrases.categories, dtype=object), phrases.count)
    return np.array([c in ("UP", "DOWN") and x is not None and not x.endswith(("upstairs", "downstairs"))
                     for c, x in zip(category_of.tolist(), phrases.standalone, strict=True)], dtype=bool)


def render_pairs(
    template: Template, verb: np.ndarray, label: np.ndarray, phrases: pa.Array, labels: pa.Array,
    dicts: Dictionaries | None = None,
) -> pa.Array:
    """template(phrases[verb], labels[label]) per row as a DictionaryArray; null where a used field is −1.

    Only the distinct (verb, label) pairs are rendered (a few thousand per chunk, not one per row);
    pairs are numbered over the dense phrase × label space, so finding them is a marking pass.
    """
    uses_verb = any(kind == "field" and v == "verb" for kind, v in template.parts)
    verb = np.asarray(verb, dtype=np.int64)
    label = np.asarray(label, dtype=np.int64)
    null = (label < 0) | ((verb < 0) & uses_verb)
    width = max(1, len(labels))
    pair = np.where(null, -1, np.maximum(verb, 0) * width + np.maximum(label, 0))
    space = max(1, len(phrases)) * width
    if space <= 1 << 24:
        used = np.zeros(space, dtype=bool)
        used[pair[~null]] = True
        distinct = np.flatnonzero(used)
        remap = np.cumsum(used, dtype=np.int64) - 1
        codes = np.where(null, -1, remap[np.maximum(pair, 0)])
    else:  # a huge vocabulary: sort instead of a mark table
        distinct, inverse = np.unique(pair[~null], return_inverse=True)
        codes = np.full(len(pair), -1, dtype=np.int64)
        codes[~null] = inverse.reshape(-1)
    v, lab = np.divmod(distinct, width)
    said = phrases.take(pa.array(v))
    if dicts is not None and dicts.motion_only >= 0:
        alone = dicts.says_alone(v, lab)
        said = pc.if_else(pa.array(alone), dicts.alone.take(pa.array(v)), said)
    rendered = template.render(said, labels.take(pa.array(lab)))
    if dicts is not None and dicts.motion_only >= 0 and (lab == dicts.motion_only).any():
        rendered = pc.if_else(pa.array(lab == dicts.motion_only), said, rendered)  # no landmark: the phrase
    indices = pa.array(codes.astype(np.int32), mask=null if null.any() else None)
    return pa.DictionaryArray.from_arrays(indices, rendered)


def _verb_column(verb: np.ndarray, label: np.ndarray, dicts: Dictionaries) -> pa.Array:
    """The positive's phrase; a motion-only row's is the phrase it says alone (codes past the phrases)."""
    alone = dicts.says_alone(verb, label)
    if not alone.any():
        return dictionary_array(verb, dicts.phrases)
    codes = np.where(alone, verb + len(dicts.phrases), verb)
    return dictionary_array(codes, pa.concat_arrays([dicts.phrases, dicts.alone]))


def _arrow(values: list | pa.Array, type_: pa.DataType) -> pa.Array:
    """Readers give lists, the spill gives Arrow arrays (:class:`.trajectories.Trajectories`)."""
    return values if isinstance(values, pa.Array) else pa.array(values, type_)


def chunk_table(
    split: str,
    trajs: Trajectories,
    steps: Steps,
    index: GraphIndex,
    keyed: KeyedSets,
    key_rows: np.ndarray,
    category: np.ndarray,
    verbs: VerbDraws,
    negatives: NegativeDraws,
    dicts: Dictionaries,
    template: Template,
    tiers: np.ndarray | None = None,
) -> pa.Table:
    """The rows of ``steps`` (all kept) as a table with :data:`WRITE_SCHEMA` (strings dictionary-coded),
    plus the ``tier`` column when ``tiers`` (tier ids of :data:`.selection.TIERS`) are given."""
    n = len(steps)
    traj_ids = dictionary_array(steps.traj, _arrow(trajs.traj_id, pa.string()))
    label = keyed.positive[key_rows]

    valid = negatives.labels >= 0
    neg_labels = negatives.labels[valid]
    neg_struct = pa.StructArray.from_arrays(
        [
            render_pairs(template, verbs.negatives[valid], neg_labels, dicts.phrases, dicts.labels, dicts),
            dictionary_array(neg_labels, dicts.labels),
            dictionary_array(negatives.hard[valid].astype(np.int64), dicts.kinds),
        ],
        fields=list(WRITE_SCHEMA.field("negatives").type.value_type),
    )
    neg_offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(valid.sum(axis=1), out=neg_offsets[1:])

    cand_offsets, cand_flat = gather_lists(dicts.cand_start, dicts.cand_count, steps.viewpoint)
    instr = KeyedList(_arrow(trajs.instructions, pa.list_(pa.string())))
    rel = rel_heading_deg(steps, index)
    elev = elevation_deg(steps, index)
    columns = {
        "split": dictionary_array(np.zeros(n, dtype=np.int64), pa.array([split], pa.string())),
        "scan": dictionary_array(dicts.vp_scan[steps.viewpoint], dicts.scans),
        "path_id": traj_ids,
        "traj_id": traj_ids,
        "step": pa.array(steps.step.astype(np.int16)),
        "num_steps": pa.array(steps.num_steps.astype(np.int16)),
        "viewpoint": dictionary_array(steps.viewpoint, dicts.vp_names),
        "next_viewpoint": dictionary_array(steps.next_viewpoint, dicts.vp_names),
        "agent_view": pa.array(steps.agent_view.astype(np.int8)),
        "target_view": pa.array(steps.target_view.astype(np.int8)),
        "rel_heading_deg": pa.array(rel.astype(np.float32), mask=np.isnan(rel)),
        "elevation_deg": pa.array(elev.astype(np.float32), mask=np.isnan(elev)),
        "category": dictionary_array(category, dicts.categories),
        "verb": _verb_column(verbs.positive, label, dicts),
        "landmark": dictionary_array(label, dicts.labels),
        "positive": render_pairs(template, verbs.positive, label, dicts.phrases, dicts.labels, dicts),
        "anchor": render_pairs(template, verbs.anchor, label, dicts.phrases, dicts.labels, dicts),
        "negatives": _list_array(neg_offsets, neg_struct),
        "num_negatives": pa.array(negatives.count.astype(np.int8)),
        **{name: dicts.keyed[name].take(key_rows) for name in KEYED_LIST_COLUMNS},
        "fallback": pa.array(keyed.fallback[key_rows]),
        "candidates": _list_array(cand_offsets, dictionary_array(dicts.cand_dst[cand_flat], dicts.vp_names)),
        "candidate_views": _list_array(cand_offsets, pa.array(dicts.cand_view[cand_flat])),
        "instructions": instr.take(steps.traj),
    }
    schema = WRITE_SCHEMA
    if tiers is not None:
        columns[TIER_COLUMN] = dictionary_array(tiers, pa.array(TIERS, pa.string()))
        schema = WRITE_SCHEMA_WITH_TIER
    return pa.Table.from_arrays([columns[f.name] for f in schema], schema=schema)
