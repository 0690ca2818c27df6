"""Precomputed CLIP view vectors, read through :func:`syfis.features.stores.open_features`,
in CLIP's joint space.

Public view-feature releases store one of three vectors per view (docs/landmarks.md, "SyFiS from public
CLIP features"):

- ``joint``: the output of ``encode_image`` (width = the model's embed width, e.g. 512 for ViT-B-32);
- ``pre-ln-post``: a vision transformer's class token as the last block leaves it (width = the
  transformer's width, e.g. 768), before ``ln_post`` and ``proj``;
- ``pre-proj``: the same token after ``ln_post``, before ``proj`` ("without the last representation
  layer").

``auto`` tells them apart by width and, at the transformer's width, by whether the vectors are already
layer-normalised with ``ln_post``'s own scale and shift. The model's own ``ln_post``/``proj`` then map
the vectors into the joint space, so scores equal those of the image path.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from syfis.errors import DataError, SyfisError
from syfis.features.stores import FeatureStore, feature_key, open_features

STAGES = ("auto", "joint", "pre-ln-post", "pre-proj")
# Rows sampled to decide whether visual-width vectors already went through ln_post.
SAMPLE_KEYS = 4
# A layer-normalised row has mean 0 and variance var/(var + eps) ≈ 1 after undoing the affine part.
NORMALISED_MEAN_TOL = 1e-3
NORMALISED_VAR_TOL = 1e-2


def check_stage(stage: str) -> str:
    if stage not in STAGES:
        raise SyfisError(f"--feature-stage {stage!r}: expected one of {', '.join(STAGES)}")
    return stage


def model_widths(model) -> tuple[int, int | None]:
    """(embed width, visual width or None): the widths a feature file may have for this model.

    The visual width is only offered where the image tower ends in ``ln_post`` → class token → ``proj``
    (open_clip's VisionTransformer with token pooling); a ResNet's attention pool has no such vector.
    """
    visual = model.visual
    embed = int(visual.output_dim)
    proj = getattr(visual, "proj", None)
    if (proj is None or getattr(visual, "ln_post", None) is None or getattr(visual, "attn_pool", None)
            is not None or getattr(visual, "pool_type", "tok") != "tok"):
        return embed, None
    return embed, int(proj.shape[0])


def check_provenance(store: FeatureStore, model_name: str, weights_id: str, explicit: bool) -> None:
    """Refuse vectors of another model; a file that names no model needs the model named by the user."""
    recorded = {k: store.provenance[k] for k in ("model", "weights") if k in store.provenance}
    if not recorded and not explicit:
        raise SyfisError(f"{store.path}: the file does not say which CLIP model made it; pass "
                         "--clip-model and --clip-pretrained explicitly (e.g. ViT-B-32 and openai for "
                         "CLIP-ViT-B-32-views.tsv)")
    for attr, want in (("model", model_name), ("weights", weights_id)):
        have = recorded.get(attr)
        if have is not None and have != want:
            raise DataError(store.path, "", f"the vectors were made with {attr} {have!r}, but the detector "
                            f"uses {want!r}", "pass the same --clip-model/--clip-pretrained as made them")


def width_error(path: Path, width: int, model_name: str, embed: int, visual: int | None) -> DataError:
    visual_text = (f"visual width {visual} (before ln_post/proj)" if visual is not None
                   else "no usable visual width (only encode_image output fits)")
    return DataError(path, "", f"{width}-wide vectors, but {model_name} has embed width {embed} "
                     f"(encode_image output) and {visual_text}",
                     "pass the --clip-model that made the file, e.g. ViT-B-32 for 512 wide, RN50x4 for 640, "
                     "RN50 for 1024")


def open_clip_features(path: str | Path, model_name: str, weights_id: str, *, explicit: bool) -> FeatureStore:
    """The feature file at ``path``, its provenance checked (before any model is loaded)."""
    store = open_features(path)
    check_provenance(store, model_name, weights_id, explicit)
    return store


class ClipFeatureReader:
    """``block(scan, viewpoint)`` → (36, embed) float32 joint-space vectors (NaN rows = not computed)."""

    def __init__(self, store: FeatureStore, model, model_name: str, stage: str = "auto") -> None:
        check_stage(stage)
        self.store = store
        self.path = store.path
        self.model = model
        self.embed, self.visual = model_widths(model)
        width = self.store.file_dim
        if width not in (self.embed, self.visual):
            raise width_error(self.path, width, model_name, self.embed, self.visual)
        if stage == "auto":
            # Where both widths are equal the file is taken as joint; --feature-stage says otherwise.
            stage = "joint" if width == self.embed else self._detect_stage()
        elif width != (self.embed if stage == "joint" else self.visual):
            want = self.embed if stage == "joint" else self.visual
            raise DataError(self.path, "", f"--feature-stage {stage} needs {want}-wide vectors for "
                            f"{model_name}, the file holds {width}-wide ones",
                            "use --feature-stage auto")
        self.stage = stage

    def _ln_post_affine(self) -> tuple[np.ndarray, np.ndarray]:
        ln = self.model.visual.ln_post
        return (ln.weight.detach().cpu().float().numpy(), ln.bias.detach().cpu().float().numpy())

    def _detect_stage(self) -> str:
        """``pre-proj`` when every sampled row is already ln_post-normalised, else ``pre-ln-post``."""
        gamma, beta = self._ln_post_affine()
        use = np.abs(gamma) > 1e-3 * max(float(np.abs(gamma).max()), 1e-12)
        rows = [r for key in self.store.keys()[:SAMPLE_KEYS] for r in self.store[key]
                if not np.isnan(r).any()]
        if not rows:
            return "pre-ln-post"
        z = (np.stack(rows)[:, use] - beta[use]) / gamma[use]
        normalised = (np.abs(z.mean(axis=1)) < NORMALISED_MEAN_TOL) & (np.abs(z.var(axis=1) - 1)
                                                                       < NORMALISED_VAR_TOL)
        return "pre-proj" if bool(normalised.all()) else "pre-ln-post"

    def keys(self) -> set[str]:
        return set(self.store.keys())

    def block(self, scan: str, viewpoint: str) -> np.ndarray | None:
        key = feature_key(scan, viewpoint)
        if key not in self.store:
            return None
        rows = np.asarray(self.store[key], dtype=np.float32)
        return rows if self.stage == "joint" else self.to_joint(rows)

    def to_joint(self, rows: np.ndarray) -> np.ndarray:
        """The model's own ``ln_post`` (for ``pre-ln-post``) and ``proj``; NaN rows stay NaN."""
        import torch

        visual = self.model.visual
        with torch.inference_mode():
            x = torch.from_numpy(rows).to(visual.proj.device, torch.float32)
            if self.stage == "pre-ln-post":
                x = visual.ln_post(x)
            x = x @ visual.proj.float()
        return x.cpu().numpy()
