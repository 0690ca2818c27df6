"""The detector interface: a detector turns views ``(scan, viewpoint, ix)`` into ranked labels + scores.

The detectors themselves (``annotations``, ``clip``) implement it; ``syfis.landmarks.registry`` names them.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass, field

ViewKey = tuple[str, str, int]
Detection = tuple[tuple[str, ...], tuple[float, ...]]


def view_name(view: ViewKey) -> str:
    scan, vp, ix = view
    return f"{scan}/{vp}/{ix}"


@dataclass
class DetectionChunk:
    """The outcome of one batch: detections, and the views skipped with their reason and culprit."""

    results: dict[ViewKey, Detection] = field(default_factory=dict)
    skipped: list[tuple[ViewKey, str, str]] = field(default_factory=list)


class Detector(ABC):
    """Maps views to their top-k labels with scores (docs/design.md §4).

    ``detector_id`` identifies everything that changes the output (model, weights, vocabulary, prompt,
    k, τ); a landmark table holds the detections of exactly one detector id.
    """

    name: str = ""
    rank: int = 0  # set by ``detect`` under torch.distributed, so per-rank outputs get distinct names

    @property
    @abstractmethod
    def detector_id(self) -> dict: ...

    @abstractmethod
    def run(self, views: list[ViewKey], *, batch_size: int, workers: int) -> Iterator[DetectionChunk]:
        """Detect ``views`` in order, one chunk per batch; a skipped view is reported, not raised."""

    def extra_views(self, views: list[ViewKey]) -> set[ViewKey]:
        """Views to process although the table has them (e.g. to write their missing embeddings)."""
        return set()

    def finalize(self, is_main: bool) -> None:
        """Called on every rank after all ranks finished and the table was merged."""
        return None


def top_k_sorted(pairs: list[tuple[str, float]], k: int | None) -> Detection:
    """Sort (label, score) by descending score, ties by label, and keep the first k."""
    ranked = sorted(pairs, key=lambda p: (-p[1], p[0]))
    if k is not None:
        ranked = ranked[:k]
    return tuple(p[0] for p in ranked), tuple(float(p[1]) for p in ranked)
