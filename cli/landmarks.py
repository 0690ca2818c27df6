"""`syfis landmarks` — detect landmarks per view into the cached landmark table (docs/design.md §4).

Scale-out: ``torchrun --nproc-per-node N $(which syfis) landmarks ...`` gives each rank a disjoint slice;
rank 0 merges into the same table a single process writes.
"""

from __future__ import annotations

import signal
from pathlib import Path

import typer
from rich.table import Table

from syfis.cli.common import console, open_data_dir, progress_option, setup_compute, threads_option
from syfis.errors import SyfisError
from syfis.runtime.interrupts import Interrupted


def _views(data, split: str | None, trajectories: Path | None, all_views: bool) -> tuple[list, str]:
    from syfis.landmarks import needed
    from syfis.world.episodes import read_episodes

    graphs = data.graphs()
    if trajectories is not None and split is not None:
        raise SyfisError("give --split or --trajectories, not both")
    episodes = None
    source = ""
    if trajectories is not None:
        episodes, source = read_episodes(trajectories), str(trajectories)
    elif split is not None:
        episodes, source = read_episodes(data.r2r_file(split)), f"split {split}"
    if all_views:
        scans = sorted({ep.scan for ep in episodes}) if episodes is not None else None
        what = f"all views of the scans of {source}" if episodes is not None else "all views of every scan"
        return needed.all_views(graphs, scans), what
    if episodes is None:
        raise SyfisError("say which views to detect: --split NAME, --trajectories FILE, or --all-views")
    return needed.views_needed(graphs, episodes), f"views needed by {source} ({len(episodes)} paths)"


def _summary(counts, what: str, table_path: Path, table_size: int) -> None:
    out = Table(title=f"landmarks: {what}", show_header=False)
    out.add_row("views needed", str(counts["needed"]))
    out.add_row("already cached", str(counts["cached"]))
    out.add_row("computed now", str(counts["computed"]))
    for reason, n in sorted(counts.skip_reasons.items()):
        out.add_row(f"skipped: {reason}", str(n))
    out.add_row("table", f"{table_path} ({table_size} views)")
    console.print(out)
    for reason, names in sorted(counts.examples.items()):
        shown = ", ".join(names[:5])
        more = f" … ({counts[reason] - 5} more)" if counts[reason] > 5 else ""
        console.print(f"[yellow]skipped ({reason}):[/] {shown}{more}", highlight=False, soft_wrap=True)


def register(app: typer.Typer) -> None:
    @app.command("landmarks")
    def landmarks(
        data_dir: Path = typer.Option(None, "--data-dir", help="Data dir (default: the sample world)."),
        split: str = typer.Option(None, "--split", help="Detect the views this R2R split needs."),
        trajectories: Path = typer.Option(None, "--trajectories", help="An R2R-schema episode file instead."),
        detector: str = typer.Option("clip", "--detector", help="clip or annotations."),
        annotations: Path = typer.Option(None, "--annotations",
                                         help="REVERIE-BBox folder (default: DATA_DIR/reverie_bbox)."),
        mapping: Path = typer.Option(None, "--mapping", help="TSV raw name -> clean name (annotations)."),
        views: Path = typer.Option(None, "--views", help="View images <scan>/<viewpoint>/<ix>.jpg|png."),
        image_embeddings: Path = typer.Option(None, "--image-embeddings",
                                              help="Precomputed CLIP view vectors (HDF5 or R2R TSV) instead "
                                              "of images."),
        feature_stage: str = typer.Option("auto", "--feature-stage",
                                          help="What --image-embeddings holds: auto, joint, pre-ln-post, "
                                          "pre-proj."),
        write_embeddings: Path = typer.Option(None, "--write-embeddings",
                                              help="Also write the image embeddings computed to this HDF5."),
        clip_model: str = typer.Option(None, "--clip-model",
                                       help="open_clip model name, or a model config .json "
                                       "(default: ViT-B-32)."),
        clip_pretrained: str = typer.Option(None, "--clip-pretrained",
                                            help="Pretrained tag, checkpoint file, or 'none' (random) "
                                            "(default: openai)."),
        vocab: Path = typer.Option(None, "--vocab", help="Label vocabulary (default: vocab/landmarks.txt)."),
        prompt: str = typer.Option("a photo of a {label}", "--prompt", help="Prompt template."),
        tau: float = typer.Option(0.01, "--tau", help="Softmax temperature τ."),
        top_k: int = typer.Option(None, "--top-k", help="Labels kept per view (clip: 5; annotations: all)."),
        batch_size: int = typer.Option(64, "--batch-size", min=1),
        workers: int = typer.Option(2, "--workers", min=0, help="DataLoader workers decoding images."),
        all_views: bool = typer.Option(False, "--all-views", help="Detect all 36 views of every viewpoint."),
        table: Path = typer.Option(None, "--table",
                                   help="Landmark table (default: landmarks/<detector>.parquet)."),
        device: str = typer.Option("auto", "--device", help="auto, cpu, cuda, cuda:N."),
        fast_decode: bool = typer.Option(False, "--fast-decode",
                                         help="Decode JPEGs at reduced scale (faster; recorded in the id)."),
        progress: bool = typer.Option(True, "--progress/--no-progress", help="Show progress."),
        threads: int = threads_option(),
        progress_every: float = progress_option(),
    ) -> None:
        """Detect landmarks per view into the cached landmark table (views already there are reused)."""
        setup_compute(threads, progress_every, torch_verb=False)
        from syfis.io.owners import file_target
        from syfis.landmarks import detect, make_detector
        from syfis.landmarks.clip import default_vocabulary_path
        from syfis.landmarks.distributed import dist_context

        table_path = file_target(table or Path("landmarks") / f"{detector}.parquet", "--table",
                                 "landmarks.parquet")
        data = open_data_dir(data_dir)
        wanted, what = _views(data, split, trajectories, all_views)
        if detector == "annotations":
            options = {"annotations": annotations or data.annotations_dir, "mapping": mapping, "top_k": top_k}
        elif detector == "clip":
            if views is None and image_embeddings is None and data.views_dirs():
                views = data.views_dirs()[0]
            options = {"model": clip_model, "pretrained": clip_pretrained,
                       "vocab": vocab or default_vocabulary_path(),
                       "prompt": prompt, "tau": tau, "top_k": top_k, "views": views,
                       "image_embeddings": image_embeddings, "write_embeddings": write_embeddings,
                       "device": device, "fast_decode": fast_decode, "feature_stage": feature_stage,
                       "table": table_path}
        else:
            options = {}
        det = make_detector(detector, **options)
        ctx = dist_context(device if detector == "clip" else "cpu")
        try:
            result, counts = detect(wanted, det, table_path, batch_size=batch_size, workers=workers,
                                    progress=progress, ctx=ctx)
        except KeyboardInterrupt:
            # every finished chunk of views is already a part file of the table
            raise Interrupted(f"interrupted by SIGINT: the views detected so far are kept in {table_path}; "
                              "rerun the same command to detect the rest", signal.SIGINT) from None
        if ctx.is_main:
            _summary(counts, what, table_path, len(result))
