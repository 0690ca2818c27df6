"""``syfis features``: encode the 36 view images of every viewpoint into the per-view feature files that
``--features`` (agent, translator) and ``--image-embeddings`` (CLIP detector) read (docs/data.md).

Encoders: any open_clip model, in its joint space (``encode_image``) or at the pre-projection width (the
class token after ``ln_post``, before ``proj``: ViTs only), or torchvision's ResNet-152 (the 2048-d global
average pool, ImageNet normalisation, on the whole view, as the R2R TSV's features). The CLIP path is the
detector's own (:func:`syfis.landmarks.clip.image_encoder`, the same loader and
:class:`~syfis.landmarks.embeddings.EmbeddingWriter`), so ``syfis landmarks --write-embeddings F`` and
``syfis features --out F`` with the same model fill the same file and never encode a view twice.

Batched through a DataLoader (decoding in workers), on the ``--device``; under torchrun each rank takes
every world-th scan and writes its own parts, rank 0 merges. Parts are flushed every
:data:`FLUSH_ROWS` rows, so an interrupted run resumes with the views it lacks. Rows of views without a
readable image stay NaN (counted).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from syfis.errors import DataError, SyfisError

ENCODERS = ("clip", "resnet152")
CLIP_STAGES = ("joint", "pre-proj")
RESNET_WEIGHTS = ("imagenet", "none")
VIEWS = 36
FLUSH_ROWS = 4096
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
R2R_VIEW_SIZE = (480, 640)  # (height, width) of the discretized Matterport3D views


@dataclass
class Encoder:
    """What a feature file records about its vectors, and how to make them."""

    model: str
    weights: str
    stage: str
    width: int
    preprocess: Callable
    encode: Callable  # preprocessed batch -> (B, width) float32 tensor
    image_size: tuple[int, int] | None = None  # ResNet: every view is resized to this (height, width)

    @property
    def attrs(self) -> dict:
        size = {"image_size": list(self.image_size)} if self.image_size else {}
        return {"encoder_stage": self.stage, **size}


def clip_encoder(model: str, pretrained: str, stage: str, device: str) -> Encoder:
    """An open_clip model's image tower: ``joint`` = encode_image, ``pre-proj`` = the same without proj."""
    from syfis.landmarks import clip_model
    from syfis.landmarks.clip import image_encoder

    if stage not in CLIP_STAGES:
        raise SyfisError(f"--stage {stage!r}: use {' or '.join(CLIP_STAGES)} for --encoder clip")
    spec = clip_model.resolve(model, pretrained)
    net, preprocess, _ = clip_model.load(spec, device)
    if stage == "pre-proj":
        if getattr(net.visual, "proj", None) is None:
            raise SyfisError(f"--stage pre-proj: {spec.name} has no projection after its class token "
                             "(a ResNet CLIP); use --stage joint")
        net.visual.proj = None  # encode_image then returns the ln_post'd class token
    import torch

    with torch.inference_mode():
        size = net.visual.image_size
        size = tuple(size) if isinstance(size, (tuple, list)) else (int(size), int(size))
        width = int(net.encode_image(torch.zeros(1, 3, *size, device=device)).shape[1])
    return Encoder(spec.name, spec.weights_id, stage, width, preprocess, image_encoder(net, device))


def resnet152_encoder(weights: str, device: str, image_size: tuple[int, int] = R2R_VIEW_SIZE) -> Encoder:
    """torchvision's ResNet-152 up to its global average pool (2048-d), ImageNet-normalised input."""
    import torch

    from syfis.features.vision_stack import import_checked

    torchvision = import_checked("torchvision")  # a pair that cannot load: one line and the fix
    from torchvision import transforms

    if weights not in RESNET_WEIGHTS:
        raise SyfisError(f"--pretrained {weights!r}: use imagenet or none for --encoder resnet152")
    if weights == "imagenet":
        # the classic ImageNet weights (IMAGENET1K_V1), the ones the R2R features' ResNet was trained like
        tv_weights = torchvision.models.ResNet152_Weights.IMAGENET1K_V1
        weights_id = f"torchvision:{tv_weights}"
        try:
            net = torchvision.models.resnet152(weights=tv_weights)
        except Exception as e:  # download errors come as URLError, OSError, RuntimeError
            raise SyfisError(f"cannot load ResNet-152 ImageNet weights: {type(e).__name__}: {str(e)[:200]} "
                             "(torchvision downloads them once to $TORCH_HOME; offline, copy them there)"
                             ) from None
    else:
        torch.manual_seed(0)  # random weights are only meaningful when reproducible
        net = torchvision.models.resnet152(weights=None)
        weights_id = "random(seed 0)"
    net.fc = torch.nn.Identity()
    net.eval().to(device)
    preprocess = transforms.Compose([transforms.Resize(image_size), transforms.ToTensor(),
                                     transforms.Normalize(IMAGENET_MEAN, IMAGENET_STD)])
    autocast_on = device.startswith("cuda")

    def encode(batch):
        with torch.inference_mode(), torch.autocast("cuda", dtype=torch.float16, enabled=autocast_on):
            return net(batch.to(device, non_blocking=True)).float()

    return Encoder("resnet152", weights_id, "pool5", 2048, preprocess, encode, tuple(image_size))


@dataclass
class FeatureRun:
    views: int = 0  # views this rank was given
    present: int = 0  # already in the file (resumed)
    encoded: int = 0
    skipped: dict[str, int] = field(default_factory=dict)  # reason -> views
    examples: list[str] = field(default_factory=list)
    rows_merged: int = 0


def _check_existing(path: Path, encoder: Encoder) -> None:
    """An existing file must hold this encoder's vectors (the writer checks model, weights and width)."""
    if not path.is_file():
        return
    import h5py

    with h5py.File(path, "r") as f:
        stage = str(f.attrs.get("encoder_stage", "joint"))  # the detector's --write-embeddings: joint
    if stage != encoder.stage:
        raise DataError(path, "", f"holds {stage} vectors, this run makes {encoder.stage} ones",
                        "write to another --out file")


def make_features(views_dir: str | Path, out: str | Path, encoder: Encoder, *, batch_size: int = 64,
                  workers: int = 2, device: str = "cpu", progress: bool = True) -> FeatureRun:
    """Encode every view of every viewpoint with images under ``views_dir`` into the HDF5 ``out``."""
    from syfis.landmarks.distributed import dist_context
    from syfis.landmarks.embeddings import EmbeddingWriter
    from syfis.landmarks.images import image_loader
    from syfis.runtime.progress import JobProgress
    from syfis.world.views import viewpoints_with_images

    out = Path(out)
    views_dir = Path(views_dir)
    if not views_dir.is_dir():
        raise DataError(views_dir, "", "views folder not found",
                        "it must hold <scan>/<viewpoint>/<ix>.jpg|png")
    ctx = dist_context(device)
    viewpoints = viewpoints_with_images(views_dir)
    if not viewpoints:
        raise DataError(views_dir, "", "no <scan>/<viewpoint>/0.jpg|png under it", "check --views")
    scans = sorted({scan for scan, _ in viewpoints})[ctx.rank::ctx.world_size]  # shard by scan
    mine = set(scans)
    views = [(scan, vp, ix) for scan, vp in viewpoints if scan in mine for ix in range(VIEWS)]
    _check_existing(out, encoder)
    writer = EmbeddingWriter(out, encoder.width, encoder.model, encoder.weights, rank=ctx.rank,
                             attrs=encoder.attrs)
    present = writer.present()
    todo = [v for v in views if v not in present]
    run = FeatureRun(views=len(views), present=len(views) - len(todo))
    loader = image_loader(views_dir, todo, encoder.preprocess, batch_size=batch_size, workers=workers,
                          pin_memory=device.startswith("cuda"))
    pending: dict = {}
    bar = JobProgress("features", len(todo), unit="views", enabled=progress and ctx.is_main)
    try:
        with bar:
            done = 0
            for indices, batch, bad in loader:
                for _i, reason, name in bad:
                    run.skipped[reason] = run.skipped.get(reason, 0) + 1
                    if len(run.examples) < 5:
                        run.examples.append(name)
                if batch is not None:
                    rows = encoder.encode(batch).cpu().numpy()
                    pending.update({todo[i]: rows[n] for n, i in enumerate(indices)})
                    run.encoded += len(indices)
                if len(pending) >= FLUSH_ROWS:
                    writer.write_part(pending)
                    pending = {}
                done += len(indices) + len(bad)
                bar.update(done)
    finally:
        writer.write_part(pending)  # an interrupted run keeps what it encoded
    ctx.barrier()
    if ctx.is_main:
        run.rows_merged = writer.merge()
    ctx.barrier()
    return run


def write_tsv(h5_path: str | Path, tsv_path: str | Path) -> int:
    """The R2R TSV of a features HDF5 (views never encoded stay NaN); returns the viewpoints written."""
    import h5py
    import numpy as np

    from syfis.features.stores import write_tsv_features

    with h5py.File(h5_path, "r") as f:
        features = {key: np.asarray(f[key], dtype=np.float32) for key in f}
    write_tsv_features(tsv_path, features)
    return len(features)
