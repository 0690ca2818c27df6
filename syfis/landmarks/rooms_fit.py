"""Fitting the room model of :mod:`syfis.landmarks.rooms` on R2R train text (`syfis vocab rooms`).

I/O at the edge of the pure functions there: reads the instructions and the REVERIE annotations of the
paths' last viewpoints (all 36 views, labels canonicalised), counts the examples, formats the file.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from syfis.io.resources import vocab_dir
from syfis.landmarks.annotations import AnnotationsDetector, file_digest
from syfis.landmarks.canonical import CANONICAL_FILE, LabelCanon, load_canonical
from syfis.landmarks.rooms import (
    MIN_POSTERIOR,
    MODEL_SCHEMA,
    ROOM_FILE,
    count_examples,
    load_room_map,
    room_examples,
    viewpoint_label_weights,
)


def annotation_labels(annotations: Path, canon: LabelCanon,
                      views: range | None = None) -> Callable[[str, str], dict[str, float]]:
    """``labels_at(scan, viewpoint)``: canonical label → summed box-area share over the viewpoint's
    views (only ``views`` when given), cached; a viewpoint without annotations shows nothing."""
    detector = AnnotationsDetector(annotations)
    cache: dict[tuple[str, str], dict[str, float]] = {}

    def labels_at(scan: str, vp: str) -> dict[str, float]:
        if (scan, vp) not in cache:
            per_view = detector.detect_viewpoint(scan, vp) or {}
            if views is not None:
                per_view = {ix: d for ix, d in per_view.items() if ix in views}
            cache[scan, vp] = viewpoint_label_weights(per_view, canon)
        return cache[scan, vp]
    return labels_at


def derive_room_model(instructions: Path, annotations: Path, canonical: Path | None = None,
                      room_types: Path | None = None) -> dict:
    """The content of ``vocab/room_model.json`` from an R2R-schema (train) file."""
    from syfis.world.episodes import read_episodes

    canon_path = Path(canonical) if canonical is not None else vocab_dir() / CANONICAL_FILE
    rooms_path = Path(room_types) if room_types is not None else vocab_dir() / ROOM_FILE
    canon = load_canonical(canon_path)
    room_map = load_room_map(rooms_path, canon)
    episodes = read_episodes(instructions, require_path=True)
    rooms, labels = count_examples(room_examples(episodes, annotation_labels(annotations, canon), room_map))
    return {"schema": MODEL_SCHEMA,
            "about": "Naive Bayes room types (syfis.landmarks.rooms.RoomModel): per room type the R2R train "
                     "instructions whose last sentence names it, per canonical label how many of them show "
                     "it at the path's last viewpoint. Made by `syfis vocab rooms`.",
            "source": {"file": Path(instructions).name, "sha256": file_digest(Path(instructions)),
                       "instructions": sum(len(ep.instructions) for ep in episodes),
                       "canonical": {"file": canon_path.name, "sha256": file_digest(canon_path)},
                       "room_types": {"file": rooms_path.name, "sha256": file_digest(rooms_path)}},
            "alpha": 1.0, "min_posterior": MIN_POSTERIOR, "rooms": rooms, "labels": labels}


def format_room_model(model: dict) -> str:
    """Stable text: one label per line."""
    head = {k: v for k, v in model.items() if k != "labels"}
    lines = ["{"] + [f"  {json.dumps(k)}: {json.dumps(v, sort_keys=True)}," for k, v in head.items()]
    items = list(model["labels"].items())
    lines.append('  "labels": {')
    lines += [f"    {json.dumps(k)}: {json.dumps(v, sort_keys=True)}" + ("," if i < len(items) - 1 else "")
              for i, (k, v) in enumerate(items)]
    return "\n".join([*lines, "  }", "}", ""])
