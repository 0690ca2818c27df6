"""``syfis features --from-annotations``: per-view features from the REVERIE object annotations.

ORACLE features: they are made from human box annotations, not from images, so an agent trained on them
is not comparable with one trained on image features (ResNet, CLIP). Every file says so in its
attributes (``kind``, ``warning``).

Row ``ix`` of viewpoint ``v`` (``(36, 3·D + 2)`` float32, the layout ``syfis.features.stores`` reads):

- ``[0, D)`` **view**: the annotated objects of view ``ix`` and of its two horizontal neighbours (same
  elevation row, ±30° heading; weight :data:`NEIGHBOUR_WEIGHT`), each object's label vector weighted by
  its box area share (``syfis.landmarks.annotations``), as a weighted mean.
- ``[D, 2D)`` **ahead**: when ``ix`` is the pointId of a navigable neighbour ``n``, the objects annotated
  anywhere at ``n`` (each label with its largest area share over ``n``'s 36 views; an object visible in no
  view :data:`UNSEEN_WEIGHT`), plus the label ``stairs`` (:data:`STAIRS_WEIGHT`) when the edge climbs; a
  neighbour without objects shows its own neighbours' (× :data:`BEYOND_WEIGHT`); several neighbours in
  one view are averaged.
- ``[2D, 3D)`` **room**: the label vector of the name of ``n``'s room type
  (``syfis.landmarks.rooms.RoomMap.infer`` on its canonical labels), zero when none.
- ``3D``, ``3D + 1``: the edge goes **up** / **down** (its elevation at least the motion rule's θe,
  ``syfis.motion.rules.DEFAULT_THETA_E_DEG``, above / below level).

Labels are canonical (``syfis.landmarks.canonical``) when a table is given. A label's vector is the
mean of its words' vectors, unit-normalised: the agent's own word embeddings (:class:`WordEmbeddingLabels`,
from a ``train-agent`` checkpoint), so the instruction's "bed" and a visible bed share a vector, or
:class:`HashedLabels` (a seeded Gaussian vector per word).
Viewpoints without an annotation file get zeros in their own view block and are counted.
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from syfis.data.datadir import DataDir
from syfis.errors import DataError
from syfis.landmarks.annotations import AnnotationsDetector
from syfis.landmarks.canonical import LabelCanon
from syfis.landmarks.rooms import RoomMap, viewpoint_label_weights
from syfis.motion.rules import DEFAULT_THETA_E_DEG
from syfis.text.vocab import instruction_words
from syfis.world.geometry import NUM_VIEWS
from syfis.world.graph import NavGraph

NEIGHBOUR_WEIGHT = 0.5  # a horizontal neighbour's objects count half as much as the view's own
STAIRS_LABEL = "stairs"
STAIRS_WEIGHT = 0.5  # a climbing edge's "stairs" counts like an object filling half the view
UNSEEN_WEIGHT = 0.01  # an object annotated at a viewpoint but visible in none of its views
BEYOND_WEIGHT = 0.5  # a neighbour with no objects of its own shows what lies one move further
HASH_DIM = 128  # the small agent's hidden size, so hashed and embedded files have the same width
KIND = "oracle-annotations"
WARNING = ("oracle annotation features made from human REVERIE object boxes, not from images: "
           "not comparable with image features (ResNet, CLIP)")
HOW_TO_GET = ("the REVERIE BBox annotations, one <scan>_<viewpoint>.json per viewpoint "
              "(github.com/YuankaiQi/REVERIE, folder tasks/REVERIE/data/BBox/), into DATA/reverie_bbox/")


def label_words(label: str) -> list[str]:
    """A label's words as the agent splits an instruction (REVERIE joins words with ``#``)."""
    return [w for w in instruction_words(label.replace("#", " ").replace("/", " ")) if w.isalnum()]


class HashedLabels:
    """A seeded Gaussian vector per word (numpy's PCG64 seeded with sha256 of ``"{seed}:{word}"``),
    a label the unit-normalised mean of its words'."""

    def __init__(self, dim: int = HASH_DIM, seed: int = 0) -> None:
        self.dim, self.seed = dim, seed
        self._cache: dict[str, np.ndarray] = {}

    @property
    def describe(self) -> str:
        return f"hashed(dim={self.dim}, seed={self.seed}, sha256 -> PCG64 Gaussian per word)"

    def word(self, word: str) -> np.ndarray:
        if word not in self._cache:
            digest = hashlib.sha256(f"{self.seed}:{word}".encode()).digest()
            rng = np.random.default_rng(int.from_bytes(digest[:8], "little"))
            self._cache[word] = rng.standard_normal(self.dim)
        return self._cache[word]

    def vector(self, label: str) -> np.ndarray:
        words = label_words(label)
        if not words:
            return np.zeros(self.dim, dtype=np.float32)
        return _unit(np.mean([self.word(w) for w in words], axis=0))


class WordEmbeddingLabels:
    """Labels in an agent's word-embedding space: the mean of the embedding rows of the label's words
    (``tokenizer.pieces``). A label none of whose words the tokenizer knows falls back to
    :class:`HashedLabels` of the same width (counted in ``unknown``)."""

    def __init__(self, tokenizer, matrix: np.ndarray, source: str) -> None:
        self.tokenizer, self.matrix, self.source = tokenizer, np.asarray(matrix, dtype=np.float64), source
        self.dim = self.matrix.shape[1]
        self.fallback = HashedLabels(self.dim)
        self.unknown: set[str] = set()

    @property
    def describe(self) -> str:
        return f"word embeddings of {self.source} (dim={self.dim}); unknown labels hashed"

    def vector(self, label: str) -> np.ndarray:
        ids = [i for w in label_words(label) for i in self.tokenizer.pieces(w) if i != self.tokenizer.unk_id]
        if not ids:
            self.unknown.add(label)
            return self.fallback.vector(label)
        return _unit(self.matrix[ids].mean(axis=0))


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return (v / n if n > 0 else v).astype(np.float32)


@dataclass
class AnnotationFeatureRun:
    scans: int = 0
    viewpoints: int = 0
    missing: list[str] = field(default_factory=list)  # "{scan}_{viewpoint}" without an annotation file
    views: int = 0
    views_nonzero: int = 0
    candidates: int = 0
    candidates_nonzero: int = 0
    climbing_edges: int = 0
    rooms_inferred: int = 0
    seconds: float = 0.0

    @property
    def candidate_coverage(self) -> float:
        return self.candidates_nonzero / self.candidates if self.candidates else 0.0


LabelVectorsLike = HashedLabels | WordEmbeddingLabels


def viewpoint_weights(per_view: dict[int, tuple[tuple[str, ...], tuple[float, ...]]],
                      names: set[str]) -> dict[str, float]:
    """Every label annotated at a viewpoint with its largest area share over the 36 views; an object
    visible in no view counts :data:`UNSEEN_WEIGHT`."""
    best = dict.fromkeys(names, UNSEEN_WEIGHT)
    for labels, scores in per_view.values():
        for n, s in zip(labels, scores, strict=True):
            best[n] = max(best.get(n, 0.0), s)
    return best


def _rows_mean(weights: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Per row of ``weights`` (..., L), Σ w·v / Σ w over the L label ``vectors`` (zero where Σ w = 0)."""
    flat = weights.reshape(-1, weights.shape[-1])  # one 2-D product: BLAS, not a loop over the batch
    total = flat.sum(axis=1, keepdims=True)
    out = np.divide(flat @ vectors, total, out=np.zeros((len(flat), vectors.shape[1]), dtype=np.float32),
                    where=total > 0)
    return out.reshape(*weights.shape[:-1], vectors.shape[1])


def horizontal_weights(area: np.ndarray) -> np.ndarray:
    """(..., 36, L) area shares -> each view's own plus NEIGHBOUR_WEIGHT × its two horizontal neighbours'
    (same elevation row, heading columns wrapping around)."""
    rows = area.reshape(*area.shape[:-2], 3, 12, area.shape[-1])
    near = np.roll(rows, 1, axis=-2) + np.roll(rows, -1, axis=-2)
    return (rows + NEIGHBOUR_WEIGHT * near).reshape(area.shape)


def _canonical_views(per_view: dict, canon: LabelCanon | None) -> dict:
    """Per view (labels, scores) with every label canonical (dropped ones left out, a label met twice
    keeps its largest score)."""
    if canon is None:
        return per_view
    out = {}
    for ix, (names, scores) in per_view.items():
        best: dict[str, float] = {}
        for n, s in zip(names, scores, strict=True):
            label = canon.canonical(n)
            if label:
                best[label] = max(best.get(label, 0.0), s)
        out[ix] = (tuple(best), tuple(best.values()))
    return out


def ahead_weights(graph: NavGraph, at: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
    """What a move to each viewpoint leads to: its own labels; for a viewpoint with none, its own
    neighbours' labels × :data:`BEYOND_WEIGHT` (largest weight per label)."""
    out: dict[str, dict[str, float]] = {}
    for vp, own in at.items():
        if own:
            out[vp] = own
            continue
        beyond: dict[str, float] = {}
        for c in graph.candidates(vp):
            for n, w in at[c.viewpoint].items():
                beyond[n] = max(beyond.get(n, 0.0), BEYOND_WEIGHT * w)
        out[vp] = beyond
    return out


def scan_features(graph: NavGraph, detector: AnnotationsDetector, labels: LabelVectorsLike,
                  run: AnnotationFeatureRun, canon: LabelCanon | None = None,
                  room_map: RoomMap | None = None) -> dict[str, np.ndarray]:
    """``{"{scan}_{viewpoint}": (36, 3·D + 2)}`` of one scan (layout in the module docstring)."""
    dim, theta_e = labels.dim, math.radians(DEFAULT_THETA_E_DEG)
    vps = graph.viewpoints
    per_view: dict[str, dict] = {}
    at: dict[str, dict[str, float]] = {}  # viewpoint -> label -> weight
    for vp in vps:
        found = detector.viewpoint_objects(graph.scan, vp)
        if found is None:
            run.missing.append(f"{graph.scan}_{vp}")
        views, names = found or ({}, set())
        per_view[vp] = _canonical_views(views, canon)
        if canon is not None:
            names = {label for n in names if (label := canon.canonical(n))}
        at[vp] = viewpoint_weights(per_view[vp], names)
    ahead = ahead_weights(graph, at)
    vocab = sorted({n for w in ahead.values() for n in w} | {STAIRS_LABEL})
    index = {n: i for i, n in enumerate(vocab)}
    vectors = np.stack([labels.vector(n) for n in vocab]).astype(np.float32)
    area = np.zeros((len(vps), NUM_VIEWS, len(vocab)), dtype=np.float32)
    ahead_rows = np.zeros((len(vps), len(vocab)), dtype=np.float32)
    rooms = np.zeros((len(vps), dim), dtype=np.float32)
    for k, vp in enumerate(vps):
        for ix, (names, scores) in per_view[vp].items():
            area[k, ix, [index[n] for n in names]] = scores
        ahead_rows[k, [index[n] for n in ahead[vp]]] = list(ahead[vp].values())
        room = room_map.infer(viewpoint_label_weights(per_view[vp])) if room_map is not None else None
        if room:
            rooms[k] = labels.vector(room_map.name(room))
            run.rooms_inferred += 1
    feats = np.zeros((len(vps), NUM_VIEWS, 3 * dim + 2), dtype=np.float32)
    feats[:, :, :dim] = _rows_mean(horizontal_weights(area), vectors)
    row_of = {vp: k for k, vp in enumerate(vps)}
    edges = [(row_of[vp], c) for vp in vps for c in graph.candidates(vp)]
    if edges:
        src = np.array([k for k, _ in edges])
        dst = np.array([row_of[c.viewpoint] for _, c in edges])
        point = np.array([c.point_id for _, c in edges])
        elevation = np.array([c.elevation for _, c in edges])
        up, down = elevation >= theta_e, elevation <= -theta_e
        weights = ahead_rows[dst]  # fancy indexing: a copy
        weights[:, index[STAIRS_LABEL]] += STAIRS_WEIGHT * (up | down)
        look = np.concatenate([_rows_mean(weights, vectors), rooms[dst], up[:, None], down[:, None]], axis=1)
        sums = np.zeros((len(vps), NUM_VIEWS, 2 * dim + 2))
        counts = np.zeros((len(vps), NUM_VIEWS, 1))
        for e in range(len(edges)):  # several neighbours in one view: their mean
            sums[src[e], point[e]] += look[e]
            counts[src[e], point[e]] += 1.0
        feats[:, :, dim:] = np.divide(sums, counts, out=np.zeros_like(sums), where=counts > 0)
        nonzero = np.any(feats != 0, axis=2)
        run.candidates += len(edges)
        run.candidates_nonzero += int(nonzero[src, point].sum())
        run.climbing_edges += int((up | down).sum())
    run.views += feats.shape[0] * NUM_VIEWS
    run.views_nonzero += int(np.any(feats != 0, axis=2).sum())
    run.viewpoints += len(vps)
    run.scans += 1
    return {f"{graph.scan}_{vp}": feats[k] for k, vp in enumerate(vps)}


def annotations_dir(data: DataDir) -> Path:
    """The data dir's ``reverie_bbox/``, or a DataError naming the missing folder and how to get it."""
    folder = data.annotations_dir
    if not folder.is_dir():
        raise DataError(folder, "", f"the data dir has no {folder.name}/ folder (REVERIE object annotations)",
                        f"download {HOW_TO_GET}")
    return folder


def file_attrs(labels: LabelVectorsLike, canon: LabelCanon | None, room_map: RoomMap | None,
               run: AnnotationFeatureRun) -> dict:
    dim = labels.dim
    return {
        "kind": KIND,
        "warning": WARNING,
        "model": "reverie-annotations",
        "weights": labels.describe,
        "layout": (f"[0,{dim}) view objects (+ horizontal neighbours x{NEIGHBOUR_WEIGHT}); "
                   f"[{dim},{2 * dim}) objects at the navigable neighbour of this pointId (+ stairs when the "
                   f"edge climbs); [{2 * dim},{3 * dim}) its room type; {3 * dim}: edge goes up; "
                   f"{3 * dim + 1}: edge goes down"),
        "canonical_labels": "syfis.landmarks.canonical" if canon is not None else "none",
        "rooms": Path(room_map.source).name if room_map is not None else "none",
        "viewpoints_without_annotations": len(run.missing),
        "candidate_coverage": run.candidate_coverage,
    }


def make_annotation_features(graphs, scans: list[str], detector: AnnotationsDetector,
                             labels: LabelVectorsLike, out: str | Path, *, canon: LabelCanon | None = None,
                             room_map: RoomMap | None = None,
                             on_scan: Callable[[int], None] | None = None) -> AnnotationFeatureRun:
    """Write every viewpoint of ``scans`` to the HDF5 ``out`` (written to ``out.tmp``, then renamed, so a
    partial file is never mistaken for a complete one)."""
    import time

    import h5py

    out = Path(out)
    tmp = out.with_name(out.name + ".tmp")
    run = AnnotationFeatureRun()
    start = time.perf_counter()
    with h5py.File(tmp, "w") as f:
        for k, scan in enumerate(scans):
            for key, feats in scan_features(graphs[scan], detector, labels, run, canon, room_map).items():
                f.create_dataset(key, data=feats)
            if on_scan:
                on_scan(k + 1)
        run.seconds = time.perf_counter() - start
        for name, value in file_attrs(labels, canon, room_map, run).items():
            f.attrs[name] = value
    os.replace(tmp, out)
    return run
