"""The detectors by name: ``make_detector("clip" | "annotations", **options)``.

Apart from the interface (``syfis.landmarks.detector``) so that each detector imports the interface and
this registry imports the detectors, with no loop between them.
"""

from __future__ import annotations

import difflib

from syfis.errors import SyfisError
from syfis.landmarks.annotations import AnnotationsDetector
from syfis.landmarks.clip import ClipDetector
from syfis.landmarks.detector import Detector

# open_clip and torch load only when a CLIP detector is built, so importing both classes is cheap
DETECTORS: dict[str, type[Detector]] = {"clip": ClipDetector, "annotations": AnnotationsDetector}


def detector_names() -> list[str]:
    return sorted(DETECTORS)


def make_detector(name: str, **options) -> Detector:
    """Build a detector by name (``clip`` or ``annotations``) with its options."""
    if name not in DETECTORS:
        close = difflib.get_close_matches(name, DETECTORS, n=3)
        hint = f" — did you mean {', '.join(close)}?" if close else ""
        raise SyfisError(f"unknown detector {name!r}{hint} (known: {', '.join(detector_names())})")
    return DETECTORS[name](**options)
