"""The dataset's Arrow schema and the columnar construction of a chunk of rows.

Strings are never formatted per row in Python: phrases and landmarks are ``take``n from small
dictionaries and joined with Arrow's vectorised string kernels; list columns are ``take``n from
per-key list arrays.
"""

from __future__ import annotations

import string
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from syfis.build.assembly import NegativeDraws, VerbDraws
from syfis.build.keyed import KeyedSets
from syfis.build.steps import Steps, elevation_deg, rel_heading_deg
from syfis.build.trajectories import Trajectories
from syfis.build.verbs import PhraseIndex
from syfis.build.world import GraphIndex
from syfis.errors import SyfisError

SCHEMA_VERSION = "syfis.dataset/1"
DEFAULT_TEMPLATE = "{verb} {landmark}"

NEGATIVE_TYPE = pa.struct([("text", pa.string()), ("landmark", pa.string()), ("kind", pa.string())])

SCHEMA = pa.schema(
    [
        ("split", pa.string()),
        ("scan", pa.string()),
        ("path_id", pa.string()),
        ("traj_id", pa.string()),
        ("step", pa.int16()),
        ("num_steps", pa.int16()),
        ("viewpoint", pa.string()),
        ("next_viewpoint", pa.string()),
        ("agent_view", pa.int8()),
        ("target_view", pa.int8()),
        ("rel_heading_deg", pa.float32()),
        ("elevation_deg", pa.float32()),
        ("category", pa.string()),
        ("verb", pa.string()),
        ("landmark", pa.string()),
        ("positive", pa.string()),
        ("anchor", pa.string()),
        ("negatives", pa.list_(NEGATIVE_TYPE)),
        ("num_negatives", pa.int8()),
        ("distinctive", pa.list_(pa.string())),
        ("hard", pa.list_(pa.string())),
        ("easy", pa.list_(pa.string())),
        ("target_labels", pa.list_(pa.string())),
        ("target_scores", pa.list_(pa.float32())),
        ("fallback", pa.bool_()),
        ("candidates", pa.list_(pa.string())),
        ("candidate_views", pa.list_(pa.int8())),
        ("instructions", pa.list_(pa.string())),
    ]
)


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


class Dictionaries:
    """Arrow arrays that row columns are ``take``n from, built once per build."""

    def __init__(self, index: GraphIndex, phrases: PhraseIndex, labels: list[str]) -> None:
        self.vp_names = pa.array(index.vp_names, pa.string())
        offsets = np.zeros(index.num_vps + 1, dtype=np.int32)
        np.cumsum(index.cand_count, out=offsets[1:])
        self.candidates = pa.ListArray.from_arrays(
            pa.array(offsets), self.vp_names.take(pa.array(index.edge_dst))
        )
        self.candidate_views = pa.ListArray.from_arrays(
            pa.array(offsets), pa.array(index.edge_view, pa.int8())
        )
        self.phrases = pa.array(phrases.phrases, pa.string())
        self.verbs = pa.array(phrases.verbs, pa.string())
        self.categories = pa.array(phrases.categories, pa.string())
        self.labels = pa.array(labels, pa.string())
        self.kinds = pa.array(["easy", "hard"], pa.string())


def _take(values: pa.Array, idx: np.ndarray) -> pa.Array:
    """``values.take`` with −1 meaning null."""
    idx = np.asarray(idx, dtype=np.int64)
    return values.take(pa.array(np.maximum(idx, 0), mask=idx < 0))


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
) -> pa.Table:
    """The rows of ``steps`` (all kept) as a table with :data:`SCHEMA`."""
    n = len(steps)
    traj = pa.array(steps.traj)
    traj_ids = pa.array(trajs.traj_id, pa.string()).take(traj)
    landmark = _take(dicts.labels, keyed.positive[key_rows])
    verb_text = _take(dicts.phrases, verbs.positive)
    anchor_text = _take(dicts.phrases, verbs.anchor)

    valid = negatives.labels >= 0
    neg_labels = dicts.labels.take(pa.array(negatives.labels[valid]))
    neg_verbs = _take(dicts.phrases, verbs.negatives[valid]) if valid.any() else pa.array([], pa.string())
    neg_struct = pa.StructArray.from_arrays(
        [
            template.render(neg_verbs, neg_labels),
            neg_labels,
            dicts.kinds.take(pa.array(negatives.hard[valid].astype(np.int64))),
        ],
        fields=list(NEGATIVE_TYPE),
    )
    neg_offsets = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(valid.sum(axis=1), out=neg_offsets[1:])

    rel = rel_heading_deg(steps, index)
    elev = elevation_deg(steps, index)
    columns = {
        "split": pa.array([split], pa.string()).take(pa.array(np.zeros(n, dtype=np.int64))),
        "scan": pa.array(trajs.scan, pa.string()).take(traj),
        "path_id": traj_ids,
        "traj_id": traj_ids,
        "step": pa.array(steps.step.astype(np.int16)),
        "num_steps": pa.array(steps.num_steps.astype(np.int16)),
        "viewpoint": dicts.vp_names.take(pa.array(steps.viewpoint)),
        "next_viewpoint": _take(dicts.vp_names, steps.next_viewpoint),
        "agent_view": pa.array(steps.agent_view.astype(np.int8)),
        "target_view": pa.array(steps.target_view.astype(np.int8)),
        "rel_heading_deg": pa.array(rel.astype(np.float32), mask=np.isnan(rel)),
        "elevation_deg": pa.array(elev.astype(np.float32), mask=np.isnan(elev)),
        "category": dicts.categories.take(pa.array(category)),
        "verb": verb_text,
        "landmark": landmark,
        "positive": template.render(verb_text, landmark),
        "anchor": template.render(anchor_text, landmark),
        "negatives": pa.ListArray.from_arrays(pa.array(neg_offsets), neg_struct),
        "num_negatives": pa.array(negatives.count.astype(np.int8)),
        "distinctive": keyed.columns["distinctive"].take(pa.array(key_rows)),
        "hard": keyed.columns["hard"].take(pa.array(key_rows)),
        "easy": keyed.columns["easy"].take(pa.array(key_rows)),
        "target_labels": keyed.columns["target_labels"].take(pa.array(key_rows)),
        "target_scores": keyed.columns["target_scores"].take(pa.array(key_rows)),
        "fallback": pa.array(keyed.fallback[key_rows]),
        "candidates": dicts.candidates.take(pa.array(steps.viewpoint)),
        "candidate_views": dicts.candidate_views.take(pa.array(steps.viewpoint)),
        "instructions": pa.array(trajs.instructions, pa.list_(pa.string())).take(traj),
    }
    return pa.Table.from_arrays([columns[f.name] for f in SCHEMA], schema=SCHEMA)
