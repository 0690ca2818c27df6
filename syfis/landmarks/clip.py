"""The CLIP detector: p(c) = softmax(cos(b, w_c) / τ) over the label vocabulary, top-k (docs/design.md §4).

Text embeddings are computed once per model, weights, vocabulary and prompt, and cached beside the
landmark table (:mod:`syfis.landmarks.label_cache`); view images stream through a DataLoader (decoding in
workers, batched inference, autocast on CUDA), or precomputed view vectors are read from any feature
file :func:`syfis.features.stores.open_features` reads (HDF5 or the R2R TSV) and
mapped into CLIP's joint space (:mod:`syfis.landmarks.clip_features`).
"""

from __future__ import annotations

import contextlib
import itertools
import os
from collections.abc import Iterator
from pathlib import Path

from syfis.errors import DataError, SyfisError
from syfis.io.resources import vocab_dir
from syfis.landmarks import clip_model
from syfis.landmarks.detector import DetectionChunk, Detector, ViewKey
from syfis.landmarks.vocabulary import Vocabulary, parse_vocabulary, read_vocabulary

DEFAULT_MODEL = "ViT-B-32"
DEFAULT_PRETRAINED = "openai"
DEFAULT_PROMPT = "a photo of a {label}"
DEFAULT_TAU = 0.01
DEFAULT_TOP_K = 5
MISSING_EMBEDDING = "missing embedding"
# Embedding rows are flushed to a part file this often, so an interrupted run keeps what it computed.
EMBEDDING_FLUSH_ROWS = 4096
# Precomputed vectors are scored this many rows per matmul (the image batch size is far too small).
FEATURE_SCORE_ROWS = 8192


def default_vocabulary_path() -> Path:
    return vocab_dir() / "landmarks.txt"


def pick_device(device: str) -> str:
    import torch

    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and int(os.environ.get("WORLD_SIZE", "1")) > 1:
        device = f"cuda:{int(os.environ.get('LOCAL_RANK', '0'))}"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise SyfisError(f"--device {device}: CUDA is not available here (use --device cpu)")
    return device


def image_encoder(model, device: str):
    """The detector's image path as a function: a batch of preprocessed views -> float32 rows of
    ``model.encode_image`` (fp16 autocast on CUDA). ``syfis features`` encodes views with it too."""
    import torch

    autocast = (torch.autocast("cuda", dtype=torch.float16) if device.startswith("cuda")
                else contextlib.nullcontext())

    def encode(batch):
        with torch.inference_mode(), autocast:
            return model.encode_image(batch.to(device, non_blocking=True)).float()

    return encode


class ClipDetector(Detector):
    name = "clip"

    def __init__(self, model: str | None = None, pretrained: str | None = None,
                 vocab: str | Path | Vocabulary | list[str] | None = None, prompt: str = DEFAULT_PROMPT,
                 tau: float = DEFAULT_TAU, top_k: int | None = DEFAULT_TOP_K, views: str | Path | None = None,
                 image_embeddings: str | Path | None = None, write_embeddings: str | Path | None = None,
                 device: str = "auto", fast_decode: bool = False, feature_stage: str = "auto", rank: int = 0,
                 table: str | Path | None = None, **unused) -> None:
        """``model``/``pretrained`` None mean the defaults (ViT-B-32 / openai), as not named by the user;
        ``table``: the landmark table the detector fills, if known (see :func:`clip_model.resolve_cached`)."""
        if isinstance(vocab, Vocabulary):
            self.vocab = vocab
        elif isinstance(vocab, list):
            self.vocab = parse_vocabulary(vocab)
        else:
            self.vocab = read_vocabulary(vocab or default_vocabulary_path())
        if "{label}" not in prompt:
            raise DataError("--prompt", "", f"prompt template {prompt!r} has no {{label}} placeholder",
                            'e.g. --prompt "a photo of a {label}"')
        if not tau > 0:
            raise DataError("--tau", "", f"temperature must be positive, got {tau}")
        top_k = DEFAULT_TOP_K if top_k is None else top_k
        if top_k < 1:
            raise DataError("--top-k", "", f"top-k must be at least 1, got {top_k}")
        if views is not None and image_embeddings is not None:
            raise SyfisError("give either --views or --image-embeddings, not both")
        if views is None and image_embeddings is None:
            raise SyfisError("the clip detector needs view images (--views DIR) or precomputed image "
                             "embeddings (--image-embeddings FILE)")
        if views is not None and not Path(views).is_dir():
            raise DataError(views, "", "views folder not found",
                            "it must hold <scan>/<viewpoint>/<ix>.jpg|png")
        if image_embeddings is not None and write_embeddings is not None:
            raise SyfisError("--write-embeddings writes embeddings computed from images; with "
                             "--image-embeddings there is nothing new to write")
        from syfis.landmarks.clip_features import check_stage

        self.feature_stage = check_stage(feature_stage)
        # A feature file that does not record its model is only read with a model the user named.
        self.model_named = model is not None and pretrained is not None
        self.model_arg = DEFAULT_MODEL if model is None else model
        self.pretrained_arg = DEFAULT_PRETRAINED if pretrained is None else pretrained
        # With the table known, the model's identity comes from the cache beside it when it can: a build
        # whose views are all in the table then never imports open_clip and torch. A resolved identity
        # is cached by finalize(), once the table is written (a failed run leaves nothing behind).
        cached = clip_model.cached_spec(self.model_arg, self.pretrained_arg, table) if table else None
        self.spec = cached or clip_model.resolve(self.model_arg, self.pretrained_arg)
        self._remember_spec_in = Path(table) if table is not None and cached is None else None
        self.prompt, self.tau, self.top_k = prompt, float(tau), int(top_k)
        self.views_dir = Path(views) if views is not None else None
        self.embeddings_path = Path(image_embeddings) if image_embeddings is not None else None
        self.write_path = Path(write_embeddings) if write_embeddings is not None else None
        self.device_option = device
        self.fast_decode = bool(fast_decode)
        self.rank = rank
        self.table_path: Path | None = None  # set by detect(): the label embeddings are cached beside it
        self._loaded = False
        self._writer = None

    @property
    def detector_id(self) -> dict:
        return {
            "detector": "clip",
            "model": self.spec.name,
            "model_config": self.spec.config_digest,
            "weights": self.spec.weights_id,
            "vocabulary": self.vocab.digest(),
            "vocabulary_size": len(self.vocab),
            "prompt": self.prompt,
            "k": self.top_k,
            "tau": self.tau,
            # Only recorded when on, so tables made with the standard decoding keep their id.
            **({"decode": "jpeg-draft"} if self.fast_decode else {}),
        }

    # --- model and text side --------------------------------------------------------------------

    def load(self) -> None:
        """Load the model and embed the vocabulary (once)."""
        if self._loaded:
            return

        self.device = pick_device(self.device_option)
        # Registers a config file's model with open_clip (a spec from the cache did not).
        clip_model.resolve_model_name(self.model_arg)
        self.model, self.preprocess, self.tokenizer = clip_model.load(self.spec, self.device)
        self.text = self.label_embeddings()
        self.embed_dim = int(self.text.shape[1])
        self.labels = self.vocab.labels
        self._encode = image_encoder(self.model, self.device)
        self._loaded = True

    def label_embeddings(self):
        """:meth:`embed_vocabulary`, read from the cache beside the landmark table when it is there
        (:mod:`syfis.landmarks.label_cache`), else computed and cached."""
        import torch

        from syfis.landmarks import label_cache

        if self.table_path is None:
            return self.embed_vocabulary()
        key = {"model": self.spec.name, "model_config": self.spec.config_digest,
               "weights": self.spec.weights_id, "vocabulary": self.vocab.digest(), "prompt": self.prompt}
        path = label_cache.cache_path(self.table_path, key)
        cached = label_cache.read(path, key, len(self.vocab.synonyms))
        if cached is not None:
            return torch.from_numpy(cached).to(self.device)
        text = self.embed_vocabulary()
        label_cache.write(path, key, text.cpu().numpy())
        return text

    def embed_vocabulary(self, batch: int = 256):
        """One unit vector per landmark: the normalised mean of its synonyms' normalised embeddings."""
        import torch
        import torch.nn.functional as F

        names = [name for synonyms in self.vocab.synonyms for name in synonyms]
        prompts = [self.prompt.replace("{label}", name) for name in names]
        parts = []
        with torch.inference_mode():
            for start in range(0, len(prompts), batch):
                tokens = self.tokenizer(prompts[start:start + batch]).to(self.device)
                parts.append(F.normalize(self.model.encode_text(tokens).float(), dim=-1))
        per_name = torch.cat(parts)
        rows, start = [], 0
        for synonyms in self.vocab.synonyms:
            rows.append(per_name[start:start + len(synonyms)].mean(dim=0))
            start += len(synonyms)
        return F.normalize(torch.stack(rows), dim=-1)

    # --- image side -----------------------------------------------------------------------------

    def encode_images(self, batch):
        return self._encode(batch)

    def score(self, image_embeddings) -> list[tuple[tuple[str, ...], tuple[float, ...]]]:
        """Top-k (labels, probabilities) per row of raw image embeddings."""
        import torch
        import torch.nn.functional as F

        with torch.inference_mode():
            b = F.normalize(image_embeddings.to(self.text.device).float(), dim=-1)
            probs = (b @ self.text.T / self.tau).softmax(dim=-1)
            values, indices = probs.topk(min(self.top_k, probs.shape[1]), dim=-1)
        import numpy as np

        # Through numpy: per-row Python work is only the two tuple() calls.
        names = np.asarray(self.labels, dtype=object)[indices.cpu().numpy()].tolist()
        return list(zip(map(tuple, names), map(tuple, values.cpu().numpy().tolist()), strict=True))

    # --- the Detector interface ----------------------------------------------------------------

    def writer(self):
        if self.write_path is None:
            return None
        if self._writer is None:
            from syfis.landmarks.embeddings import EmbeddingWriter

            self.load()
            self._writer = EmbeddingWriter(self.write_path, self.embed_dim, self.spec.name,
                                           self.spec.weights_id, rank=self.rank)
        return self._writer

    def extra_views(self, views: list[ViewKey]) -> set[ViewKey]:
        """Views to process even when the table has them: those lacking a written embedding."""
        writer = self.writer()
        if writer is None:
            return set()
        present = writer.present()
        return {v for v in views if v not in present}

    def finalize(self, is_main: bool) -> None:
        if is_main and self._remember_spec_in is not None:
            clip_model.remember_spec(self.model_arg, self.pretrained_arg, self._remember_spec_in, self.spec)
        if is_main and self.writer() is not None:
            self.writer().merge()

    def run(self, views: list[ViewKey], *, batch_size: int = 64,
            workers: int = 2) -> Iterator[DetectionChunk]:
        if not views:
            return
        if self.embeddings_path is not None:
            from syfis.landmarks.clip_features import open_clip_features

            store = open_clip_features(self.embeddings_path, self.spec.name, self.spec.weights_id,
                                       explicit=self.model_named)
            self.load()
            yield from self._run_embeddings(views, store, batch_size)
        else:
            self.load()
            yield from self._run_images(views, batch_size, workers)

    def _run_images(self, views: list[ViewKey], batch_size: int, workers: int) -> Iterator[DetectionChunk]:
        from syfis.landmarks.images import image_loader

        size = self.model.visual.image_size
        draft = max(size) if isinstance(size, (tuple, list)) else int(size)
        loader = image_loader(self.views_dir, views, self.preprocess, batch_size=batch_size, workers=workers,
                              pin_memory=self.device.startswith("cuda"),
                              draft_size=draft if self.fast_decode else None)
        writer = self.writer()
        pending: dict = {}
        try:
            for indices, batch, bad in loader:
                chunk = DetectionChunk(skipped=[(views[i], reason, name) for i, reason, name in bad])
                if batch is not None:
                    emb = self.encode_images(batch)
                    for i, det in zip(indices, self.score(emb), strict=True):
                        chunk.results[views[i]] = det
                    if writer is not None:
                        rows = emb.cpu().numpy()
                        pending.update({views[i]: rows[n] for n, i in enumerate(indices)})
                        if len(pending) >= EMBEDDING_FLUSH_ROWS:
                            writer.write_part(pending)
                            pending = {}
                yield chunk
        finally:
            if writer is not None:
                writer.write_part(pending)

    def _run_embeddings(self, views: list[ViewKey], store, batch_size: int) -> Iterator[DetectionChunk]:
        import numpy as np
        import torch

        from syfis.landmarks.clip_features import ClipFeatureReader

        reader = ClipFeatureReader(store, self.model, self.spec.name, stage=self.feature_stage)
        rows_per_chunk = max(batch_size, FEATURE_SCORE_ROWS)
        for start in range(0, len(views), rows_per_chunk):
            chunk = DetectionChunk()
            batch = views[start:start + rows_per_chunk]
            keys, blocks = [], []
            # Views come sorted: one read per viewpoint, and its rows taken in one indexing step.
            for (scan, vp), group in itertools.groupby(batch, key=lambda v: (v[0], v[1])):
                group = list(group)
                block = reader.block(scan, vp)
                ixs = np.fromiter((v[2] for v in group), dtype=np.int64, count=len(group))
                rows = block[ixs] if block is not None else None
                ok = ~np.isnan(rows).any(axis=1) if rows is not None else np.zeros(len(group), bool)
                for view, good in zip(group, ok.tolist(), strict=True):
                    if good:
                        keys.append(view)
                    else:
                        chunk.skipped.append((view, MISSING_EMBEDDING,
                                              f"{self.embeddings_path}[{scan}_{vp}][{view[2]}]"))
                if rows is not None:
                    blocks.append(rows[ok])
            if keys:
                scored = self.score(torch.from_numpy(np.concatenate(blocks)))
                chunk.results.update(zip(keys, scored, strict=True))
            yield chunk
