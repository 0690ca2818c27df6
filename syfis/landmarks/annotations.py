"""Landmarks from human object annotations in the REVERIE BBox format (docs/design.md §4).

``<dir>/<scan>_<viewpoint>.json`` = ``{viewpoint: {objId: {name, visible_pos[ix], bbox2d[[x, y, w, h]]}}}``.
The labels of view ix are the names of the objects visible in it, ranked by box area; score = area /
(640·480). An object name that occurs several times in a view counts with its largest box.
"""

from __future__ import annotations

import csv
import hashlib
from collections.abc import Iterator
from itertools import groupby
from pathlib import Path

from syfis.errors import DataError
from syfis.io.jsonio import read_json
from syfis.landmarks.detector import Detection, DetectionChunk, Detector, ViewKey, top_k_sorted

IMAGE_WIDTH, IMAGE_HEIGHT = 640, 480
IMAGE_AREA = IMAGE_WIDTH * IMAGE_HEIGHT


def normalise_name(raw: str) -> str:
    """REVERIE joins the words of a name with ``#`` (``coffee#table``)."""
    return " ".join(raw.replace("#", " ").lower().split())


def read_name_mapping(path: str | Path) -> dict[str, str]:
    """Raw name → clean name, from a TSV.

    With a header holding ``raw_category`` and ``category`` (Matterport3D's category_mapping.tsv) those
    columns are used; otherwise the first two columns. A clean name left empty drops the object.
    """
    path = Path(path)
    try:
        with path.open(encoding="utf-8", newline="") as f:
            rows = list(csv.reader(f, delimiter="\t"))
    except (OSError, UnicodeDecodeError) as e:
        raise DataError(path, "", f"cannot read the name mapping: {e}") from None
    if not rows:
        raise DataError(path, "", "the name mapping is empty", "one `raw<TAB>clean` pair per line")
    src, dst, start = 0, 1, 0
    header = [h.strip() for h in rows[0]]
    if "raw_category" in header and "category" in header:
        src, dst, start = header.index("raw_category"), header.index("category"), 1
    mapping: dict[str, str] = {}
    for lineno, row in enumerate(rows[start:], start=start + 1):
        if not row or (len(row) == 1 and not row[0].strip()) or row[0].startswith("#"):
            continue
        if len(row) <= max(src, dst):
            raise DataError(path, f"line {lineno}", f"expected at least {max(src, dst) + 1} tab-separated "
                            f"columns, got {len(row)}", "write `raw<TAB>clean` per line")
        mapping[normalise_name(row[src])] = normalise_name(row[dst])
    return mapping


def file_digest(path: Path) -> str:
    return "sha256:" + hashlib.sha256(path.read_bytes()).hexdigest()


def view_areas(record: object, viewpoint: str, file: Path) -> dict[int, list[tuple[str, float]]]:
    """Per view index, (raw name, box area) of every object visible in it."""
    if not isinstance(record, dict) or viewpoint not in record or not isinstance(record[viewpoint], dict):
        raise DataError(file, "", f"expected {{{viewpoint!r}: {{objId: object}}}} (REVERIE BBox format)")
    out: dict[int, list[tuple[str, float]]] = {}
    for obj_id, obj in record[viewpoint].items():
        where = f"object {obj_id}"
        if not isinstance(obj, dict) or not isinstance(obj.get("name"), str):
            raise DataError(file, where, "object has no string 'name'")
        pos, boxes = obj.get("visible_pos", []), obj.get("bbox2d", [])
        if not isinstance(pos, list) or not isinstance(boxes, list) or len(pos) != len(boxes):
            raise DataError(file, where, "'visible_pos' and 'bbox2d' must be lists of the same length")
        for ix, box in zip(pos, boxes, strict=True):
            if not (isinstance(ix, int) and 0 <= ix < 36 and isinstance(box, list) and len(box) == 4
                    and all(isinstance(v, (int, float)) for v in box)):
                raise DataError(file, where, f"bad view {ix!r} or box {box!r}",
                                "views are 0-35 and boxes [x, y, w, h] in pixels")
            out.setdefault(ix, []).append((obj["name"], float(box[2]) * float(box[3])))
    return out


class AnnotationsDetector(Detector):
    name = "annotations"

    def __init__(self, annotations: str | Path, mapping: str | Path | None = None,
                 top_k: int | None = None, **unused) -> None:
        self.dir = Path(annotations)
        if not self.dir.is_dir():
            raise DataError(self.dir, "", "annotations folder not found",
                            "pass --annotations DIR holding <scan>_<viewpoint>.json (REVERIE BBox format)")
        self.mapping_path = Path(mapping) if mapping else None
        self.mapping = read_name_mapping(self.mapping_path) if self.mapping_path else {}
        if top_k is not None and top_k < 1:
            raise DataError("--top-k", "", f"top-k must be at least 1, got {top_k}")
        self.top_k = top_k
        self._clean: dict[str, str] = {}

    @property
    def detector_id(self) -> dict:
        return {
            "detector": "annotations",
            "format": "reverie_bbox",
            "score": f"box area / {IMAGE_WIDTH}x{IMAGE_HEIGHT}",
            "mapping": file_digest(self.mapping_path) if self.mapping_path else None,
            "k": self.top_k,
        }

    def clean(self, raw: str) -> str:
        if raw not in self._clean:  # a few thousand raw names, looked up ~40 times each
            name = normalise_name(raw)
            self._clean[raw] = self.mapping.get(name, name)
        return self._clean[raw]

    def detect_viewpoint(self, scan: str, viewpoint: str) -> dict[int, Detection] | None:
        """Detections of all 36 views of a viewpoint, or None when it has no annotation file."""
        found = self.viewpoint_objects(scan, viewpoint)
        return None if found is None else found[0]

    def viewpoint_objects(self, scan: str, viewpoint: str) -> tuple[dict[int, Detection], set[str]] | None:
        """(detections of the 36 views, clean names of every object annotated at the viewpoint, those
        visible in no view included), or None when it has no annotation file."""
        file = self.dir / f"{scan}_{viewpoint}.json"
        if not file.is_file():
            return None
        record = read_json(file)
        areas = view_areas(record, viewpoint, file)
        names = {self.clean(obj["name"]) for obj in record[viewpoint].values()} - {""}
        out: dict[int, Detection] = {}
        for ix in range(36):
            if ix not in areas:
                out[ix] = ((), ())
                continue
            best: dict[str, float] = {}
            for raw, area in areas[ix]:
                name = self.clean(raw)
                if name:
                    best[name] = max(best.get(name, 0.0), min(area / IMAGE_AREA, 1.0))
            out[ix] = top_k_sorted(list(best.items()), self.top_k)
        return out, names

    def run(self, views: list[ViewKey], *, batch_size: int = 256,
            workers: int = 0) -> Iterator[DetectionChunk]:
        chunk = DetectionChunk()
        for (scan, vp), group in groupby(views, key=lambda v: (v[0], v[1])):
            per_view = self.detect_viewpoint(scan, vp)
            for view in group:
                if per_view is None:
                    chunk.skipped.append((view, "missing annotations", f"{scan}_{vp}.json"))
                else:
                    chunk.results[view] = per_view[view[2]]
            if len(chunk.results) + len(chunk.skipped) >= batch_size:
                yield chunk
                chunk = DetectionChunk()
        if chunk.results or chunk.skipped:
            yield chunk
