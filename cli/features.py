"""`syfis features` — encode view images into the per-view feature files training and CLIP read."""

from __future__ import annotations

from pathlib import Path

import typer

from syfis.cli.common import (
    console,
    device_option,
    err_console,
    open_data_dir,
    overwrite_option,
    setup_compute,
    threads_option,
)


def register(app: typer.Typer) -> None:
    @app.command("features")
    def features(
        out: Path = typer.Option(..., "--out", help="HDF5 file to write: \"<scan>_<viewpoint>\" -> (36, D)."),
        views: Path = typer.Option(
            None, "--views", help="View images <scan>/<viewpoint>/<ix>.jpg|png (default: DATA/views/)."
        ),
        data_dir: Path = typer.Option(None, "--data-dir", help="Data dir whose views/ to encode."),
        encoder: str = typer.Option("clip", "--encoder", help="clip (any open_clip model) or resnet152."),
        model: str = typer.Option("ViT-B-32", "--model", help="clip: open_clip model name or config JSON."),
        pretrained: str = typer.Option(
            None, "--pretrained",
            help="clip: open_clip weights tag or checkpoint file (default openai); resnet152: imagenet "
                 "(default) or none (random weights, for tests).",
        ),
        stage: str = typer.Option(
            "joint", "--stage", help="clip: joint (encode_image) or pre-proj (the class token before proj)."
        ),
        image_size: str = typer.Option(
            "480x640", "--image-size", metavar="HxW", help="resnet152: views are resized to this first."
        ),
        tsv: Path = typer.Option(None, "--tsv", help="Also write the R2R TSV layout here."),
        overwrite: bool = overwrite_option("--tsv, and --out of --from-annotations (images resume)"),
        batch_size: int = typer.Option(64, "--batch-size", min=1),
        workers: int = typer.Option(2, "--workers", min=0, help="Image-decoding worker processes."),
        from_annotations: bool = typer.Option(
            False, "--from-annotations",
            help="ORACLE features from the data dir's REVERIE object boxes (reverie_bbox/), not images.",
        ),
        word_vectors: Path = typer.Option(
            None, "--word-vectors",
            help="--from-annotations: label vectors from this train-agent checkpoint's word embeddings "
                 "(default: seeded hashing).",
        ),
        hash_dim: int = typer.Option(128, "--hash-dim", min=1,
                                     help="--from-annotations: hashed label width."),
        device: str = device_option(),
        threads: int = threads_option(),
    ) -> None:
        """Encode the 36 views of every viewpoint (open_clip or ResNet-152): --features / --image-embeddings.

        --from-annotations: oracle features from the REVERIE boxes instead (docs/data.md).

        Multi-GPU: torchrun --nproc_per_node N -m syfis.cli.app features ... (rank r takes every N-th scan).
        Rerunning the same command resumes: views already in --out are not encoded again.
        """
        if from_annotations:
            _from_annotations(data_dir, out, word_vectors, hash_dim, overwrite)
            return
        from syfis.encode.images import ENCODERS, clip_encoder, make_features, resnet152_encoder, write_tsv
        from syfis.errors import SyfisError
        from syfis.io.owners import file_target, new_file
        from syfis.runtime.devices import resolve_device

        file_target(out, "--out", "features.h5")
        new_file(tsv, "--tsv", "features.tsv", overwrite=overwrite)
        if encoder not in ENCODERS:
            raise SyfisError(f"--encoder {encoder!r}: use {' or '.join(ENCODERS)}")
        if views is None:
            found = open_data_dir(data_dir).views_dirs()
            if not found:
                raise SyfisError("no --views given and the data dir has no views/ folder: pass --views DIR")
            views = found[0]
        setup_compute(threads)
        dev = str(resolve_device(device))
        if encoder == "clip":
            enc = clip_encoder(model, pretrained or "openai", stage, dev)
        else:
            try:
                h, w = (int(x) for x in image_size.lower().split("x"))
            except ValueError:
                raise SyfisError(f"--image-size {image_size!r}: use HxW, e.g. 480x640") from None
            enc = resnet152_encoder(pretrained or "imagenet", dev, (h, w))
        run = make_features(views, out, enc, batch_size=batch_size, workers=workers, device=dev)
        for reason, n in sorted(run.skipped.items()):
            err_console.print(f"[yellow]{n:,} views skipped: {reason} (e.g. {run.examples[0]}); their rows "
                              "stay NaN[/]", highlight=False)
        console.print(f"{enc.model} {enc.stage} ({enc.width}-d, {enc.weights}): {run.encoded:,} views "
                      f"encoded, {run.present:,} already in {out}", highlight=False)
        if tsv is not None:
            from syfis.landmarks.distributed import dist_context

            if dist_context(dev).is_main:
                console.print(f"R2R TSV: {write_tsv(out, tsv):,} viewpoints -> {tsv}", highlight=False)


def _from_annotations(data_dir: Path | None, out: Path, word_vectors: Path | None, hash_dim: int,
                      overwrite: bool) -> None:
    """`--from-annotations`: every viewpoint of every scan from reverie_bbox/, with the summary."""
    from syfis.encode.annotations import (
        WARNING,
        HashedLabels,
        WordEmbeddingLabels,
        annotations_dir,
        make_annotation_features,
    )
    from syfis.io.owners import new_file
    from syfis.landmarks.annotations import AnnotationsDetector
    from syfis.landmarks.canonical import load_canonical
    from syfis.landmarks.rooms import load_room_map
    from syfis.runtime.progress import JobProgress

    new_file(out, "--out", "features.h5", overwrite=overwrite)
    data = open_data_dir(data_dir)
    detector = AnnotationsDetector(annotations_dir(data))
    if word_vectors is not None:
        from syfis.agent.checkpoint import load_checkpoint
        from syfis.text.tokenizer import tokenizer_from_dict

        ckpt = load_checkpoint(word_vectors)
        matrix = ckpt["model"]["vln_bert.embeddings.word_embeddings.weight"].float().numpy()
        labels = WordEmbeddingLabels(tokenizer_from_dict(ckpt["tokenizer"]), matrix, str(word_vectors))
    else:
        labels = HashedLabels(hash_dim)
    canon = load_canonical()
    room_map = load_room_map(canon=canon)
    graphs = data.graphs()
    scans = graphs.scans()
    with JobProgress("annotation features", len(scans), unit="scans") as bar:
        run = make_annotation_features(graphs, scans, detector, labels, out, canon=canon, room_map=room_map,
                                       on_scan=bar.update)
    if run.missing:
        err_console.print(f"[yellow]{len(run.missing):,} viewpoints have no annotation file (e.g. "
                          f"{run.missing[0]}.json): their views are zero[/]", highlight=False)
    if isinstance(labels, WordEmbeddingLabels) and labels.unknown:
        err_console.print(f"{len(labels.unknown):,} labels with no word in {word_vectors}'s vocabulary were "
                          f"hashed (e.g. {sorted(labels.unknown)[0]!r})", highlight=False)
    console.print(
        f"{run.scans} scans, {run.viewpoints:,} viewpoints ({len(run.missing):,} without annotations) in "
        f"{run.seconds:.1f} s -> {out}\n"
        f"{run.views_nonzero / max(run.views, 1):.1%} of views and {run.candidate_coverage:.1%} of the "
        f"{run.candidates:,} navigable candidates have a non-zero feature; {run.climbing_edges:,} edges "
        f"climb; {run.rooms_inferred:,} rooms inferred\n{WARNING}", highlight=False)
