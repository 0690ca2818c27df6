"""Landmark detection (docs/design.md §4): detectors, the cached landmark table, and the views a build needs.

``make_detector("clip" | "annotations", **options)`` builds a detector; ``detect(views, detector, path)``
fills the table at ``path`` and returns it with counts; ``LandmarkTable.read(path)`` reads it back and
``views_needed(graphs, episodes)`` lists the views a SyFiS build looks at.
"""

from syfis.landmarks.detector import (
    Detection,
    DetectionChunk,
    Detector,
    ViewKey,
)
from syfis.landmarks.needed import all_views, views_needed
from syfis.landmarks.registry import detector_names, make_detector
from syfis.landmarks.run import DetectionCounts, detect
from syfis.landmarks.table import LandmarkTable

__all__ = [
    "Detection",
    "DetectionChunk",
    "DetectionCounts",
    "Detector",
    "LandmarkTable",
    "ViewKey",
    "all_views",
    "detect",
    "detector_names",
    "make_detector",
    "views_needed",
]
