"""``syfis validate``: check every file of a data dir and report each problem with file, record and reason.

A run is a sequence of small checks, one per file group (connectivity graphs, R2R-schema splits,
FG-R2R, REVERIE BBox annotations, visual features, view folders). Each returns a :class:`GroupReport`
with its counts; all problems go to one non-strict :class:`~syfis.errors.ProblemSink`. Errors make
the data dir unusable for some stage; warnings are suspicious values or documented, counted skips.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from syfis.data.datadir import DataDir
from syfis.errors import DataError, Problem, ProblemSink
from syfis.io.atomicfile import write_text_atomic
from syfis.io.jsonio import read_json
from syfis.world import geometry
from syfis.world.episodes import (
    Episode,
    check_distances,
    check_episodes_against_graphs,
    parse_episodes,
    read_fgr2r,
)
from syfis.world.graph import CONNECTIVITY_SUFFIX, NavGraph, load_graph, scan_of_connectivity_file
from syfis.world.views import view_image_path, viewpoints_with_images

# progress(group, done, total) — the CLI draws it with rich; the library stays free of terminal code.
Progress = Callable[[str, int, int], None]


@dataclass
class GroupReport:
    """Counts for one file group, e.g. "connectivity" or "r2r/R2R_train.json"."""

    name: str
    files: int = 0
    records: int = 0
    errors: int = 0
    warnings: int = 0
    note: str = ""


@dataclass
class ValidationReport:
    data_dir: str
    groups: list[GroupReport] = field(default_factory=list)
    problems: list[Problem] = field(default_factory=list)

    @property
    def errors(self) -> list[Problem]:
        return [p for p in self.problems if p.is_error]

    @property
    def warnings(self) -> list[Problem]:
        return [p for p in self.problems if not p.is_error]

    @property
    def ok(self) -> bool:
        return not self.errors

    def group(self, name: str) -> GroupReport:
        for g in self.groups:
            if g.name == name:
                return g
        raise KeyError(name)

    def to_dict(self) -> dict:
        return {
            "data_dir": self.data_dir,
            "ok": self.ok,
            "errors": len(self.errors),
            "warnings": len(self.warnings),
            "groups": [g.__dict__ for g in self.groups],
            "problems": [p.to_dict() for p in self.problems],
        }

    def write_json(self, path: str | Path) -> None:
        """Write the report atomically (temp name, then rename)."""
        write_text_atomic(json.dumps(self.to_dict(), indent=2) + "\n", path)


class _Counter:
    """Counts the problems a check adds to the shared sink, for its group's row."""

    def __init__(self, sink: ProblemSink) -> None:
        self.sink = sink
        self.start = len(sink.problems)

    def fill(self, group: GroupReport) -> GroupReport:
        new = self.sink.problems[self.start:]
        group.errors = sum(p.is_error for p in new)
        group.warnings = len(new) - group.errors
        return group


# --- connectivity ---------------------------------------------------------------------------------


def check_graphs(dd: DataDir, sink: ProblemSink, progress: Progress | None = None
                 ) -> tuple[GroupReport, dict[str, NavGraph], set[str]]:
    """Load every graph; returns the report, the graphs that loaded cleanly and the scans that did not."""
    counter = _Counter(sink)
    group = GroupReport("connectivity")
    files = sorted(dd.connectivity_dir.glob(f"*{CONNECTIVITY_SUFFIX}"))
    group.files = len(files)
    graphs: dict[str, NavGraph] = {}
    broken: set[str] = set()
    if not files:
        sink.add(dd.connectivity_dir, "", f"no *{CONNECTIVITY_SUFFIX} files",
                 "get the graphs with `syfis download r2r --to DIR`")
    for k, path in enumerate(files):
        scan = scan_of_connectivity_file(path)
        before = len(sink.errors)
        graph = load_graph(path, sink)
        if graph is None or len(sink.errors) > before:
            broken.add(scan)
        else:
            _check_symmetric(graph, path, sink)
            graphs[scan] = graph
            group.records += len(graph.ids)
        if progress:
            progress(group.name, k + 1, len(files))
    _check_scans_txt(dd, files, sink)
    group.note = f"{sum(len(g) for g in graphs.values())} included"
    return counter.fill(group), graphs, broken


def _check_symmetric(graph: NavGraph, file: Path, sink: ProblemSink) -> None:
    # Matterport3D graphs are undirected (all 90 official ones are symmetric) and shortest paths
    # treat them so; a one-way edge means a corrupt or hand-edited file.
    for a, nbs in graph.neighbors.items():
        for b in nbs:
            if a not in graph.neighbors.get(b, ()):
                sink.add(file, f"record {graph.index[a]} ({a})",
                         f"edge {a} -> {b} has no reverse edge (unobstructed is not symmetric)")


def _check_scans_txt(dd: DataDir, files: list[Path], sink: ProblemSink) -> None:
    listing = dd.connectivity_dir / "scans.txt"
    if not listing.is_file():
        return
    listed = [line.strip() for line in listing.read_text(encoding="utf-8").splitlines() if line.strip()]
    present = {scan_of_connectivity_file(p) for p in files}
    for n, scan in enumerate(listed):
        if scan not in present:
            sink.add(listing, f"line {n + 1}", f"scan {scan} is listed but has no connectivity file")


# --- R2R-schema episodes --------------------------------------------------------------------------


def check_episode_file(path: Path, name: str, graphs: dict[str, NavGraph], broken: set[str],
                       sink: ProblemSink) -> GroupReport:
    counter = _Counter(sink)
    group = GroupReport(name, files=1)
    try:
        data = read_json(path)
    except DataError as e:
        sink.problems.append(e.problem)
        return counter.fill(group)
    group.records = len(data) if isinstance(data, list) else 0
    episodes = parse_episodes(data, path, sink)
    _check_unique_ids(episodes, path, sink)
    _report_broken_scans(episodes, broken, path, sink)
    usable = [ep for ep in episodes if ep.scan not in broken]
    check_episodes_against_graphs(usable, graphs, path, sink)
    check_distances(usable, graphs, path, sink)
    group.note = f"{sum(len(ep.instructions) for ep in episodes)} instr."
    return counter.fill(group)


def _check_unique_ids(episodes: list[Episode], path: Path, sink: ProblemSink) -> None:
    seen: set[str] = set()
    for ep in episodes:
        if ep.path_id in seen:
            sink.add(path, f"path_id {ep.path_id}", "duplicate path_id: instruction ids would collide")
        seen.add(ep.path_id)


def _report_broken_scans(episodes: Sequence[Episode], broken: set[str], path: Path, sink: ProblemSink
                         ) -> None:
    counts: dict[str, int] = {}
    for ep in episodes:
        if ep.scan in broken:
            counts[ep.scan] = counts.get(ep.scan, 0) + 1
    for scan, n in sorted(counts.items()):
        # A warning: this file is not known to be wrong, but its paths on this scan went unchecked.
        sink.warn(path, f"scan {scan}", f"{n} episodes not checked: the graph of scan {scan} has errors")


def check_fgr2r_file(path: Path, name: str, graphs: dict[str, NavGraph], broken: set[str],
                     sink: ProblemSink) -> GroupReport:
    counter = _Counter(sink)
    group = GroupReport(name, files=1)
    try:
        episodes, problems = read_fgr2r(path)
    except DataError as e:
        sink.problems.append(e.problem)
        return counter.fill(group)
    sink.extend(problems)
    group.records = len(episodes)
    _report_broken_scans(episodes, broken, path, sink)
    check_episodes_against_graphs([ep for ep in episodes if ep.scan not in broken], graphs, path, sink)
    n_subs = sum(len(s) for ep in episodes for s in ep.sub_instructions)
    group.note = f"{n_subs} sub-instr."
    return counter.fill(group)


# --- REVERIE BBox annotations ---------------------------------------------------------------------


def check_annotations(dd: DataDir, graphs: dict[str, NavGraph], broken: set[str], sink: ProblemSink,
                      progress: Progress | None = None) -> GroupReport | None:
    root = dd.annotations_dir
    if not root.is_dir():
        return None
    counter = _Counter(sink)
    group = GroupReport("reverie_bbox")
    files = sorted(root.glob("*.json"))
    group.files = len(files)
    for k, path in enumerate(files):
        group.records += _check_annotation_file(path, graphs, broken, sink)
        if progress and (k % 200 == 0 or k + 1 == len(files)):
            progress(group.name, k + 1, len(files))
    group.note = "objects"
    return counter.fill(group)


def _check_annotation_file(path: Path, graphs: dict[str, NavGraph], broken: set[str],
                           sink: ProblemSink) -> int:
    """Check one ``<scan>_<viewpoint>.json``; returns its number of objects."""
    stem = path.stem
    if "_" not in stem:
        sink.add(path, "", "an annotation file must be named <scan>_<viewpoint>.json")
        return 0
    scan, vp = stem.split("_", 1)
    try:
        data = read_json(path)
    except DataError as e:
        sink.problems.append(e.problem)
        return 0
    if not isinstance(data, dict) or list(data) != [vp]:
        keys = list(data)[:3] if isinstance(data, dict) else type(data).__name__
        sink.add(path, "", f"expected an object with the single key {vp!r} (the viewpoint), got {keys}")
        return 0
    if scan not in broken:
        graph = graphs.get(scan)
        if graph is None:
            sink.add(path, "", f"unknown scan {scan!r} (no connectivity file)")
        elif vp not in graph.index:
            sink.add(path, "", f"viewpoint {vp} is not in the graph of scan {scan}")
    objects = data[vp]
    if not isinstance(objects, dict):
        sink.add(path, vp, "the viewpoint's value must be an object {objId: {name, visible_pos, bbox2d}}")
        return 0
    for obj_id, obj in objects.items():
        _check_annotation_object(path, f"object {obj_id}", obj, sink)
    return len(objects)


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_annotation_object(path: Path, where: str, obj: object, sink: ProblemSink) -> None:
    if not isinstance(obj, dict):
        sink.add(path, where, "object entry is not a JSON object")
        return
    if not isinstance(obj.get("name"), str) or not obj["name"]:
        sink.add(path, where, "missing or empty 'name'")
    pos = obj.get("visible_pos")
    boxes = obj.get("bbox2d")
    if not isinstance(pos, list) or not isinstance(boxes, list):
        sink.add(path, where, "'visible_pos' and 'bbox2d' must be lists")
        return
    bad_ix = [v for v in pos if not (isinstance(v, int) and not isinstance(v, bool)
                                     and 0 <= v < geometry.NUM_VIEWS)]
    if bad_ix:
        sink.add(path, where, f"visible_pos holds {bad_ix[0]!r}: view indices are integers 0-35")
    if len(boxes) != len(pos):
        sink.add(path, where, f"{len(pos)} visible views but {len(boxes)} boxes in bbox2d (one per view)")
        return
    for k, box in enumerate(boxes):
        if not (isinstance(box, list) and len(box) == 4 and all(_is_number(v) for v in box)
                and box[2] >= 0 and box[3] >= 0):
            sink.add(path, f"{where} bbox2d[{k}]", f"{box!r} is not [x, y, w, h] with w, h >= 0")
            return


# --- view folders ---------------------------------------------------------------------------------


def check_views(views_dir: Path, name: str, graphs: dict[str, NavGraph], broken: set[str],
                sink: ProblemSink, images: bool = False, progress: Progress | None = None) -> GroupReport:
    """Every viewpoint folder is a known viewpoint with all 36 views; with ``images``, every image is
    also decoded (slow: a truncated or garbage file otherwise passes until a report or detector reads it)."""
    counter = _Counter(sink)
    group = GroupReport(name)
    folders = list(viewpoints_with_images(views_dir))
    for done, (scan, vp) in enumerate(folders, 1):
        group.records += 1
        where = f"{scan}/{vp}"
        if scan not in broken:
            graph = graphs.get(scan)
            if graph is None:
                sink.add(views_dir, where, f"unknown scan {scan!r} (no connectivity file)")
            elif vp not in graph.index:
                sink.add(views_dir, where, f"viewpoint {vp} is not in the graph of scan {scan}")
        missing = [ix for ix in range(geometry.NUM_VIEWS) if view_image_path(views_dir, scan, vp, ix) is None]
        group.files += geometry.NUM_VIEWS - len(missing)
        if missing:
            sink.add(views_dir, where, f"{len(missing)} of 36 view images missing (first: {missing[0]})",
                     "a view folder holds <ix>.jpg or <ix>.png for every ix 0-35")
        if images:
            for ix in range(geometry.NUM_VIEWS):
                path = view_image_path(views_dir, scan, vp, ix)
                reason = undecodable(path) if path is not None else None
                if reason:
                    sink.add(path, "", f"view image cannot be decoded ({reason})",
                             "re-extract or re-download it; `syfis inspect --html` shows it as unreadable")
            if progress and (done % 50 == 0 or done == len(folders)):
                progress(f"decoding {name}", done, len(folders))
    group.note = "viewpoints, images decoded" if images else "viewpoints"
    return counter.fill(group)


def undecodable(path: Path) -> str | None:
    """Why the image at ``path`` cannot be decoded in full (``None`` when it can)."""
    from PIL import Image

    try:
        with Image.open(path) as image:
            image.load()  # decodes every pixel: a truncated JPEG fails here, not at open()
    except (OSError, ValueError, SyntaxError) as e:  # PIL's UnidentifiedImageError is an OSError
        return f"{type(e).__name__}: {e}"
    return None


# --- visual features ------------------------------------------------------------------------------

FEATURE_SUFFIXES = (".h5", ".hdf5", ".tsv")


def check_features(dd: DataDir, graphs: dict[str, NavGraph], broken: set[str], sink: ProblemSink
                   ) -> GroupReport | None:
    """Every feature file opens, its keys are ``{scan}_{viewpoint}`` of known viewpoints, coverage counted.

    Only the keys and the first array's shape are read: full feature files run to gigabytes.
    """
    files = sorted(p for p in dd.features_dir.glob("*") if p.suffix.lower() in FEATURE_SUFFIXES) \
        if dd.features_dir.is_dir() else []
    if not files:
        return None
    from syfis.features.stores import open_features

    counter = _Counter(sink)
    group = GroupReport("features", files=len(files))
    dims = []
    for path in files:
        try:
            store = open_features(path)
        except DataError as e:
            sink.problems.append(e.problem)
            continue
        keys = store.keys()
        group.records += len(keys)
        dims.append(f"{path.name}: {store.file_dim}")
        unknown = [k for k in keys if not _known_viewpoint_key(k, graphs, broken)]
        if unknown:
            sink.add(path, unknown[0],
                     f"{len(unknown)} keys are not '<scan>_<viewpoint>' of a known viewpoint")
        covered = set(keys)
        scans = {k.split("_", 1)[0] for k in keys}
        missing = sum(f"{scan}_{vp}" not in covered
                      for scan in scans if scan in graphs for vp in graphs[scan].viewpoints)
        if missing:
            sink.warn(path, "", f"{missing} included viewpoints of its {len(scans)} scans have no features")
    group.note = "D " + ", ".join(dims)
    return counter.fill(group)


def _known_viewpoint_key(key: str, graphs: dict[str, NavGraph], broken: set[str]) -> bool:
    scan, _, vp = key.partition("_")
    if scan in broken:
        return True  # its graph's own errors are reported; do not pile on
    graph = graphs.get(scan)
    return graph is not None and vp in graph.index


# --- the whole data dir ---------------------------------------------------------------------------


def validate_data_dir(root: str | Path, progress: Progress | None = None,
                      images: bool = False) -> ValidationReport:
    """Run every check on a data dir (``images``: also decode every view image). Raises
    :class:`DataError` only when ``root`` is not a data dir."""
    dd = DataDir.open(root)
    sink = ProblemSink(strict=False)
    report = ValidationReport(str(dd.root))
    graph_group, graphs, broken = check_graphs(dd, sink, progress)
    report.groups.append(graph_group)

    splits = dd.splits()
    if not splits:
        sink.warn(dd.root / "r2r", "", "no r2r/R2R_<split>.json files: nothing to build from")
    for split in splits:
        report.groups.append(check_episode_file(dd.r2r_file(split), f"r2r/R2R_{split}.json",
                                                graphs, broken, sink))
        if progress:
            progress(f"r2r {split}", 1, 1)
    for path in sorted((dd.root / "fgr2r").glob("FGR2R_*.json")):
        report.groups.append(check_fgr2r_file(path, f"fgr2r/{path.name}", graphs, broken, sink))
    annotations = check_annotations(dd, graphs, broken, sink, progress)
    if annotations is not None:
        report.groups.append(annotations)
    features = check_features(dd, graphs, broken, sink)
    if features is not None:
        report.groups.append(features)
    for views_dir in dd.views_dirs():
        name = str(views_dir.relative_to(dd.root))
        report.groups.append(check_views(views_dir, name, graphs, broken, sink, images, progress))
    report.problems = sink.problems
    return report
