"""Building the sample world into a data directory, and the cached default world.

The layout and every file format are those of the real data (``docs/sample_world.md``)::

    connectivity/<scan>_connectivity.json, connectivity/scans.txt
    r2r/R2R_{train,val_seen,val_unseen,test}.json, r2r/split_scans.json
    fgr2r/FGR2R_{train,val_seen}.json
    r4r/R4R_{train,val_seen,val_unseen}.json, r4r/FGR4R_{train,val_seen}.json   (`syfis derive r4r`)
    r2r_last/R2R-Last_{train,val_seen,val_unseen,test}.json                   (`syfis derive r2r-last`)
    reverie_bbox/<scan>_<viewpoint>.json
    views/<scan>/<viewpoint>/<ix>.png          (images=True)
    features/sample_features.h5                (features=True)
    plans/<scan>.png                           floor plans (plans=True)
    sample_world.json                          the build's config; written last
"""

from __future__ import annotations

import json
import os
import random
import shutil
import tempfile
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from syfis.data.datadir import DataDir
from syfis.errors import SyfisError
from syfis.runtime.determinism import stable_seed
from syfis.sample.annotations import house_annotations, reverie_json
from syfis.sample.cues import ViewEvidence, sector_weights
from syfis.sample.derived import write_derived
from syfis.sample.episodes import connectivity_records, episode_record, house_graph, sample_paths
from syfis.sample.house import House, generate_house
from syfis.sample.presets import WorldPreset, world_preset
from syfis.world.graph import NavGraph

SAMPLE_WORLD_VERSION = 4  # bump whenever the generated files change, so cached worlds are rebuilt
MARKER = "sample_world.json"
_OUTPUTS = ("connectivity", "r2r", "fgr2r", "r4r", "r2r_last", "reverie_bbox", "views", "features", "plans",
            MARKER)


@dataclass(frozen=True)
class SampleWorldConfig:
    seed: int = 0
    num_train_houses: int = 8
    num_unseen_houses: int = 3
    num_test_houses: int = 2
    paths_per_house: int = 40
    val_seen_paths_per_house: int = 8
    images: bool = False
    features: bool = False
    feature_dim: int = 512
    plans: bool = False
    version: int = SAMPLE_WORLD_VERSION
    preset: str = "default"  # syfis.sample.presets: what the features and instructions show

    def marker(self) -> dict:
        """The record of ``sample_world.json``. The default preset is left out, so the default world's
        files stay those of the worlds built before presets existed."""
        d = asdict(self)
        if d["preset"] == "default":
            del d["preset"]
        return d


DEFAULT_CONFIG = SampleWorldConfig()


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _dump(path: Path, data: object, style: str) -> None:
    """JSON written the way each real file is: compact graphs, indented episode and annotation files."""
    if style == "compact":
        text = json.dumps(data, separators=(",", ":"))
    elif style == "r2r":  # the official release: Python 2 json with indent=2 (", " leaves trailing blanks)
        text = json.dumps(data, indent=2, separators=(", ", ": "))
    else:
        text = json.dumps(data, indent=int(style))
    _write_text(path, text)


def build_sample_world(
    out_dir: str | Path,
    *,
    seed: int = 0,
    num_train_houses: int | None = None,
    num_unseen_houses: int | None = None,
    num_test_houses: int | None = None,
    paths_per_house: int | None = None,
    val_seen_paths_per_house: int | None = None,
    images: bool = False,
    features: bool = False,
    feature_dim: int = 512,
    plans: bool = False,
    progress: bool = False,
    preset: str = "default",
) -> DataDir:
    """Generate the sample world into ``out_dir`` (created; must be empty or an earlier sample world).

    Train and val_seen episodes come from the train houses (different paths); val_unseen and test
    each from their own held-out houses. The same arguments always give byte-identical files.
    ``preset`` (:data:`syfis.sample.presets.PRESETS`) picks the house and path counts not given and
    what the features and instructions show: ``default`` or ``ablation``.
    """
    p = world_preset(preset)
    cfg = SampleWorldConfig(
        seed,
        p.num_train_houses if num_train_houses is None else num_train_houses,
        p.num_unseen_houses if num_unseen_houses is None else num_unseen_houses,
        p.num_test_houses if num_test_houses is None else num_test_houses,
        p.paths_per_house if paths_per_house is None else paths_per_house,
        p.val_seen_paths_per_house if val_seen_paths_per_house is None else val_seen_paths_per_house,
        images,
        features,
        feature_dim,
        plans,
        preset=preset,
    )
    _check(cfg)
    root = Path(out_dir)
    _prepare(root)
    for sub in ("connectivity", "r2r", "fgr2r", "reverie_bbox"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    n_houses = cfg.num_train_houses + cfg.num_unseen_houses + cfg.num_test_houses
    houses = [generate_house(seed, i, p.one_edge_per_view) for i in range(n_houses)]
    by_split = split_houses(houses, cfg)
    episodes = _Episodes()
    annotations: dict[str, dict] = {}
    room_evidence: dict[str, ViewEvidence] = {}  # ablation: per house, what each view's sector shows
    for house in houses:
        graph, annotations[house.scan], evidence = write_house(root, house, p)
        if evidence is not None:
            room_evidence[house.scan] = evidence
        add_episodes(episodes, house, graph, house_plan(house, by_split, cfg), cfg.seed,
                     evidence if p.landmark_moves else None)
    write_episode_files(root, episodes, houses, by_split, cfg)
    write_derived(DataDir.open(root))  # R4R and R2R-Last, new files beside the R2R ones
    write_optional_files(root, cfg, houses, annotations, room_evidence, progress)
    _dump(root / MARKER, cfg.marker(), "2")
    return DataDir.open(root)


def _check(cfg: SampleWorldConfig) -> None:
    """Refuse a world without a train or unseen house or paths, or features of no dimension."""
    if (min(cfg.num_train_houses, cfg.num_unseen_houses) < 1 or cfg.num_test_houses < 0
            or cfg.paths_per_house < 1):
        raise SyfisError(
            "the sample world needs at least one train and one unseen house and one path per house"
        )
    if cfg.features and cfg.feature_dim < 1:
        raise SyfisError(f"feature_dim must be a positive number of dimensions, got {cfg.feature_dim}")


def split_houses(houses: list[House], cfg: SampleWorldConfig) -> dict[str, list[House]]:
    """The houses of each split, in generation order: train (also val_seen's), then val_unseen, then test."""
    n_train, n_unseen = cfg.num_train_houses, cfg.num_unseen_houses
    return {
        "train": houses[:n_train],
        "val_unseen": houses[n_train : n_train + n_unseen],
        "test": houses[n_train + n_unseen :],
    }


def house_plan(
    house: House, by_split: dict[str, list[House]], cfg: SampleWorldConfig
) -> list[tuple[str, int]]:
    """(split, number of paths) to sample in ``house``, in sampling order."""
    if house in by_split["train"]:
        return [("train", cfg.paths_per_house), ("val_seen", cfg.val_seen_paths_per_house)]
    if house in by_split["val_unseen"]:
        return [("val_unseen", cfg.paths_per_house)]
    return [("test", cfg.paths_per_house)]


def write_house(
    root: Path, house: House, p: WorldPreset
) -> tuple[NavGraph, dict[str, dict], ViewEvidence | None]:
    """A house's connectivity and REVERIE box files; returns its graph, its annotations and (when the
    preset needs it) what each of its views shows."""
    records = connectivity_records(house)
    _dump(root / "connectivity" / f"{house.scan}_connectivity.json", records, "compact")
    graph = house_graph(house, records)
    ann = house_annotations(house, p.annotation_range)
    for vp, objs in ann.items():
        _write_text(root / "reverie_bbox" / f"{house.scan}_{vp}.json", reverie_json(vp, objs))
    evidence = house_evidence(house, ann) if p.view_rooms or p.landmark_moves else None
    return graph, ann, evidence


@dataclass
class _Episodes:
    """The R2R and FG-R2R records of every split; path ids run on across houses from 1."""

    r2r: dict[str, list[dict]] = field(
        default_factory=lambda: {s: [] for s in ("train", "val_seen", "val_unseen", "test")}
    )
    fg: dict[str, list[dict]] = field(default_factory=lambda: {s: [] for s in ("train", "val_seen")})
    path_id: int = 0


def add_episodes(episodes: _Episodes, house: House, graph: NavGraph, plan: list[tuple[str, int]], seed: int,
                 evidence: ViewEvidence | None) -> None:
    """Sample the ``plan``'s paths in ``house`` (one seeded RNG per house; no path twice) and add their
    records; ``evidence`` lets the instructions name what the views show (ablation)."""
    rng = random.Random(stable_seed("syfis-sample-paths", seed, house.scan))
    taken: set[tuple[str, str]] = set()
    for split, count in plan:
        for path, heading in sample_paths(house, graph, count, rng, taken):
            episodes.path_id += 1
            rec, fg_rec = episode_record(
                house, graph, path, heading, episodes.path_id, seed, test=split == "test", evidence=evidence,
            )
            episodes.r2r[split].append(rec)
            if split in episodes.fg:
                episodes.fg[split].append(fg_rec)


def write_episode_files(root: Path, episodes: _Episodes, houses: list[House],
                        by_split: dict[str, list[House]], cfg: SampleWorldConfig) -> None:
    """connectivity/scans.txt, the R2R and FG-R2R files of each split, and r2r/split_scans.json."""
    _write_text(root / "connectivity" / "scans.txt", "\n".join(sorted(h.scan for h in houses)))
    for split, recs in episodes.r2r.items():
        if split != "test" or cfg.num_test_houses:  # no test houses: no test file, rather than an empty one
            _dump(root / "r2r" / f"R2R_{split}.json", recs, "r2r")
    for split, recs in episodes.fg.items():
        _dump(root / "fgr2r" / f"FGR2R_{split}.json", recs, "4")
    split_scans = {
        "train": [h.scan for h in by_split["train"]],
        "val_seen": [h.scan for h in by_split["train"]],
        "val_unseen": [h.scan for h in by_split["val_unseen"]],
        "test": [h.scan for h in by_split["test"]],
    }
    _dump(root / "r2r" / "split_scans.json", split_scans, "1")


def write_optional_files(root: Path, cfg: SampleWorldConfig, houses: list[House],
                         annotations: dict[str, dict], room_evidence: dict[str, ViewEvidence],
                         progress: bool) -> None:
    """The view images, the feature file and the floor plans, each when the config asks for it."""
    p = world_preset(cfg.preset)
    if cfg.images:
        from syfis.sample.render import write_view_images

        write_view_images(root / "views", houses, annotations, progress=progress)
    if cfg.features:
        from syfis.sample.features import write_features

        write_features(
            root / "features" / "sample_features.h5", houses, annotations, cfg.seed, cfg.feature_dim,
            evidence=room_evidence if p.view_rooms else None,
            room_weight=p.room_weight,
            noise_std=p.noise_std,
        )
    if cfg.plans:
        from syfis.sample.plans import write_floor_plans

        write_floor_plans(root / "plans", houses)


def house_evidence(house: House, annotations: dict[str, dict[str, dict]]) -> ViewEvidence:
    """What each view's sector of the house's included viewpoints shows (objects, room shares)."""
    from syfis.sample.view_rooms import view_room_evidence

    included = [vp for vp in house.viewpoints if vp.included]
    return ViewEvidence(
        {vp.vid: sector_weights(annotations[vp.vid]) for vp in included},
        {vp.vid: view_room_evidence(house, vp) for vp in included},
    )


def _prepare(root: Path) -> None:
    """Refuse to write into a folder holding anything but an earlier sample world; clear that one."""
    if root.exists() and not root.is_dir():
        raise SyfisError(f"{root} is a file; give a folder for the sample world")
    if root.exists() and any(root.iterdir()):
        if not (root / MARKER).is_file():
            raise SyfisError(f"{root} is not empty and is not a sample world; give an empty or new folder")
        for name in _OUTPUTS:
            p = root / name
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()
    root.mkdir(parents=True, exist_ok=True)


def cache_root() -> Path:
    env = os.environ.get("SYFIS_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "syfis"


def _read_marker(root: Path) -> dict | None:
    try:
        return json.loads((root / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def default_sample_world(images: bool = False, features: bool = False) -> DataDir:
    """The default sample world, built once into the cache and reused.

    It lives in ``$SYFIS_CACHE`` (default ``~/.cache/syfis``) under ``sample-world-v<N>`` (with
    ``-images`` / ``-features`` appended for those options). It is built in a temporary folder and
    renamed into place, so an interrupted build is never mistaken for a complete one; a folder whose
    recorded config differs from the current one is rebuilt.
    """
    return cached_sample_world("default", images=images, features=features)


def preset_config(preset: str) -> SampleWorldConfig:
    """The full config of a preset's world (its house and path counts, default seed and options)."""
    if preset == "default":
        return DEFAULT_CONFIG
    p = world_preset(preset)
    return SampleWorldConfig(
        num_train_houses=p.num_train_houses,
        num_unseen_houses=p.num_unseen_houses,
        num_test_houses=p.num_test_houses,
        paths_per_house=p.paths_per_house,
        val_seen_paths_per_house=p.val_seen_paths_per_house,
        preset=preset,
    )


def cached_sample_world(preset: str = "default", images: bool = False, features: bool = False) -> DataDir:
    """A preset's world, built once into the cache like :func:`default_sample_world`: the ablation
    world lives in ``sample-world-ablation-v<N>[-images][-features]``."""
    cfg = replace(preset_config(preset), images=images, features=features)
    name = (
        "sample-world"
        + ("" if preset == "default" else f"-{preset}")
        + f"-v{SAMPLE_WORLD_VERSION}"
        + ("-images" if images else "")
        + ("-features" if features else "")
    )
    final = cache_root() / name
    if _read_marker(final) == cfg.marker():
        return DataDir.open(final)
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{name}.", dir=final.parent))
    except OSError as e:
        raise SyfisError(f"cannot write the sample-world cache {final.parent} ({e.strerror}): set "
                         "$SYFIS_CACHE to a writable folder, or pass --data-dir") from None
    try:
        fields = {k: v for k, v in asdict(cfg).items() if k != "version"}
        build_sample_world(tmp, **fields, progress=images)
        os.chmod(tmp, 0o755)  # mkdtemp makes it private; the finished world is an ordinary folder
        if _read_marker(final) == cfg.marker():  # another process finished the same build meanwhile
            return DataDir.open(final)
        if final.exists():
            stale = final.with_name(f".{name}.stale.{os.getpid()}")
            os.replace(final, stale)
            shutil.rmtree(stale, ignore_errors=True)
        try:
            os.replace(tmp, final)
        except OSError:
            # another process finished the same build first; keep theirs if it is complete
            if _read_marker(final) != cfg.marker():
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return DataDir.open(final)
