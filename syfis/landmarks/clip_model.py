"""Loading an open_clip model by name + pretrained tag or local checkpoint, with clear errors.

``model`` is a registered open_clip architecture (``open_clip.list_models()``), an ``hf-hub:`` /
``local-dir:`` name, or the path of an architecture JSON (``{embed_dim, vision_cfg, text_cfg}``), which is
registered under its file stem. ``pretrained`` is a tag of that model (``openai``), the path of a
checkpoint file, or None / ``none`` for random weights (seeded, for benchmarks).
"""

from __future__ import annotations

import contextlib
import difflib
import hashlib
import json
import os
import threading
import urllib.error
import urllib.request
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from syfis.errors import DataError, SyfisError
from syfis.features.vision_stack import import_open_clip
from syfis.io.hashing import sha256_file
from syfis.landmarks import spec_cache

RANDOM_WEIGHTS = "none"


@dataclass(frozen=True)
class ClipSpec:
    """A resolved model choice: open_clip name, weights, and their identities for the detector id."""

    name: str
    pretrained: str | None  # tag, checkpoint path, or None (random weights)
    config_digest: str
    weights_id: str

    @property
    def is_file(self) -> bool:
        return self.pretrained is not None and Path(self.pretrained).is_file()


def _sha256(path: Path) -> str:
    return "sha256:" + sha256_file(path)


def _looks_like_path(value: str) -> bool:
    return "/" in value or "\\" in value or Path(value).suffix in (".pt", ".pth", ".bin", ".safetensors",
                                                                     ".ckpt", ".npz")


def resolve_model_name(model: str) -> str:
    """The open_clip architecture name for ``model``, registering a config JSON path if given."""
    open_clip = import_open_clip()

    if model.startswith(("hf-hub:", "local-dir:")):
        return model
    path = Path(model)
    if path.suffix == ".json":
        if not path.is_file():
            raise DataError(path, "", "model config file not found")
        try:
            cfg = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as e:
            raise DataError(path, "", f"cannot read the model config: {e}") from None
        if not (isinstance(cfg, dict) and all(k in cfg for k in ("embed_dim", "vision_cfg", "text_cfg"))):
            raise DataError(path, "", "an open_clip model config needs 'embed_dim', 'vision_cfg' and "
                            "'text_cfg'", "copy the layout of open_clip/model_configs/ViT-B-32.json")
        open_clip.add_model_config(path)
        return path.stem
    known = open_clip.list_models()
    cleaned = model.replace("/", "-")
    if cleaned not in known:
        close = difflib.get_close_matches(cleaned, known, n=5, cutoff=0.5)
        hint = f"close ones: {', '.join(close)}" if close else "see `open_clip.list_models()`"
        raise SyfisError(f"unknown open_clip model {model!r} ({hint}; or pass the path of a model "
                         f"config .json)")
    return cleaned


RANDOM_WEIGHTS_ID = "random(seed=0)"


def _pretrained_kind(pretrained: str | None) -> str:
    """``random`` (no weights), ``file`` (a checkpoint path) or ``tag`` (a name open_clip knows)."""
    if pretrained is None or pretrained.strip().lower() in ("", RANDOM_WEIGHTS, "random"):
        return "random"
    return "file" if Path(pretrained).exists() or _looks_like_path(pretrained) else "tag"


def _hash_in_background(pretrained: str | None) -> Future | None:
    """The checkpoint's sha256 (its weights id), started in a thread when ``pretrained`` is a file.

    Hashing a 600 MB ViT-B-32 checkpoint takes ~0.5 s; hashlib and file reads release the GIL, so it
    runs on a free core while torch, torchvision and open_clip are imported (~6 s of one core).
    """
    if pretrained is None or not Path(pretrained).is_file():
        return None
    pool = ThreadPoolExecutor(1)
    future = pool.submit(_sha256, Path(pretrained))
    pool.shutdown(wait=False)  # the hash goes on; ``resolve`` waits for its result
    return future


def _checkpoint_id(path: Path, hashing: Future | None = None) -> str:
    if not path.is_file():
        raise DataError(path, "", "checkpoint file not found",
                        "--clip-pretrained takes a tag of the model (e.g. openai) or a checkpoint file")
    try:
        return hashing.result() if hashing is not None else _sha256(path)
    except OSError as e:
        raise DataError(path, "", f"cannot read the checkpoint: {e}") from None


def resolve(model: str, pretrained: str | None) -> ClipSpec:
    """Check the model name and weights without loading anything heavy (the checkpoint is hashed)."""
    hashing = _hash_in_background(pretrained)
    open_clip = import_open_clip()

    name = resolve_model_name(model)
    cfg = open_clip.get_model_config(name) if not name.startswith("hf-hub:") else {"hf": name}
    config_digest = "blake2b:" + hashlib.blake2b(
        json.dumps(cfg, sort_keys=True).encode(), digest_size=16).hexdigest()
    if name.startswith(("hf-hub:", "local-dir:")):
        return ClipSpec(name, None, config_digest, name)
    kind = _pretrained_kind(pretrained)
    if kind == "random":
        return ClipSpec(name, None, config_digest, RANDOM_WEIGHTS_ID)
    if kind == "file":
        return ClipSpec(name, str(pretrained), config_digest, _checkpoint_id(Path(pretrained), hashing))
    tags = open_clip.list_pretrained_tags_by_model(name)
    if pretrained not in tags:
        close = difflib.get_close_matches(pretrained, tags, n=5, cutoff=0.4) or tags
        raise SyfisError(f"{pretrained!r} is neither a pretrained tag of {name} nor a checkpoint file "
                         f"(tags of {name}: {', '.join(close) or 'none'})")
    return ClipSpec(name, pretrained, config_digest, pretrained)


def _spec_key(model: str, pretrained: str | None) -> dict | None:
    kind = _pretrained_kind(pretrained)
    return spec_cache.key_of(model, kind if kind != "tag" else f"tag:{pretrained}")


def cached_spec(model: str, pretrained: str | None, table_path: str | Path) -> ClipSpec | None:
    """:func:`resolve`'s answer from the cache beside the landmark table at ``table_path``
    (:mod:`.spec_cache`) without importing open_clip or torch; None when it is not there."""
    key = _spec_key(model, pretrained)
    stored = spec_cache.read(table_path, key) if key is not None else None
    if stored is None:
        return None
    kind = _pretrained_kind(pretrained)
    if kind == "file":  # a checkpoint's id is its content: hashed each time, never cached
        weights_id = _checkpoint_id(Path(pretrained))
        return ClipSpec(stored["name"], str(pretrained), stored["config_digest"], weights_id)
    return ClipSpec(stored["name"], None if kind == "random" else pretrained, stored["config_digest"],
                    stored["weights_id"])


def remember_spec(model: str, pretrained: str | None, table_path: str | Path, spec: ClipSpec) -> None:
    """Cache ``spec`` (:func:`resolve` of ``model`` and ``pretrained``) for :func:`cached_spec`."""
    key = _spec_key(model, pretrained)
    if key is not None:
        weights = "" if _pretrained_kind(pretrained) == "file" else spec.weights_id
        spec_cache.write(table_path, key, {"name": spec.name, "config_digest": spec.config_digest,
                                           "weights_id": weights})


OFFLINE_HINT = "without network access, pass a local checkpoint file to --clip-pretrained"
# A connection to the hub that does not open within this time counts as no network.
NETWORK_PROBE_S = 1.5


def _env_offline() -> bool:
    return any(os.environ.get(name, "").strip().lower() in ("1", "true", "yes", "on")
               for name in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE"))


def _hub_reachable(timeout: float = NETWORK_PROBE_S) -> bool:
    """Whether the hub answers an HTTP request within ``timeout`` s (DNS included: it runs in a thread).

    An answer, not an open TCP connection: sandboxes and captive networks accept connections that then
    never reply, which is exactly where hub clients hang in retries.
    """
    endpoint = os.environ.get("HF_ENDPOINT", "https://huggingface.co")
    ok = threading.Event()

    def probe() -> None:
        try:
            with urllib.request.urlopen(urllib.request.Request(endpoint, method="HEAD"), timeout=timeout):
                ok.set()
        except urllib.error.HTTPError:
            ok.set()  # the server answered, if only with an error status
        except (OSError, ValueError):
            pass

    threading.Thread(target=probe, daemon=True).start()
    return ok.wait(timeout)


def _cached_weights(spec: ClipSpec) -> bool:
    """Whether open_clip would find the weights of ``spec`` without downloading anything."""
    open_clip = import_open_clip()
    from open_clip import pretrained as op

    if spec.name.startswith("hf-hub:"):
        repo, files = spec.name[len("hf-hub:"):], ["open_clip_config.json"]
    else:
        cfg = open_clip.get_pretrained_cfg(spec.name, spec.pretrained) or {}
        if cfg.get("file"):
            return Path(cfg["file"]).is_file()
        hub = cfg.get("hf_hub", "")
        if not hub:
            url = cfg.get("url", "")
            return bool(url) and (Path.home() / ".cache" / "clip" / os.path.basename(url)).is_file()
        repo, filename = os.path.split(hub)
        filename = filename or getattr(op, "HF_WEIGHTS_NAME", "open_clip_pytorch_model.bin")
        # open_clip prefers a .safetensors twin of the file when there is one.
        alternatives = getattr(op, "_get_safe_alternatives", lambda _name: [])(filename)
        files = [*alternatives, filename]
    try:
        from huggingface_hub import try_to_load_from_cache
    except ImportError:
        return False
    return any(isinstance(try_to_load_from_cache(repo, f), str) for f in files)


def check_weights_available(spec: ClipSpec) -> None:
    """Fail at once (not after a minute of hub retries) when tagged weights cannot be had offline."""
    if spec.pretrained is None and not spec.name.startswith("hf-hub:"):
        return  # random weights
    if spec.is_file or spec.name.startswith("local-dir:") or _cached_weights(spec):
        return
    reason = ("HF_HUB_OFFLINE is set" if _env_offline()
              else None if _hub_reachable() else "the Hugging Face Hub cannot be reached")
    if reason is not None:
        raise SyfisError(f"open_clip {spec.name} weights {spec.weights_id!r} come from the Hugging Face Hub "
                         f"on first use, are not in its local cache, and {reason} ({OFFLINE_HINT})")


@contextlib.contextmanager
def skipped_random_init():
    """While it is active, torch's initialisers (``torch.nn.init.*_``) leave tensors as they are.

    For building a model whose every parameter is then overwritten by a strict checkpoint load:
    ViT-B-32's random initialisation is seconds of CPU spent on values that are thrown away. Only
    parameters are left uninitialised — buffers (attention masks) are computed as usual — and a strict
    load fails on any parameter the checkpoint lacks, so none can stay uninitialised unnoticed.
    """
    import torch.nn.init as init

    names = [n for n in dir(init) if n.endswith("_") and not n.startswith("_") and callable(getattr(init, n))]
    saved = {n: getattr(init, n) for n in names}

    def keep(tensor, *args, **kwargs):
        return tensor

    try:
        for n in names:
            setattr(init, n, keep)
        yield
    finally:
        for n, f in saved.items():
            setattr(init, n, f)


def load(spec: ClipSpec, device: str):
    """(model in eval mode, image preprocess, tokenizer).

    A checkpoint file is loaded strictly (open_clip's ``load_checkpoint``) into a model built without
    its random initialisation (:func:`skipped_random_init`).
    """
    open_clip = import_open_clip()
    import torch

    check_weights_available(spec)

    if spec.pretrained is None:
        torch.manual_seed(0)  # random weights are only meaningful when reproducible
    init = skipped_random_init() if spec.is_file else contextlib.nullcontext()
    try:
        with init:
            model, _, preprocess = open_clip.create_model_and_transforms(
                spec.name, pretrained=spec.pretrained, device=device)
    except Exception as e:  # open_clip raises RuntimeError/KeyError/pickle errors for bad weights
        if spec.is_file:
            raise DataError(spec.pretrained, "", f"cannot load this checkpoint into {spec.name}: "
                            f"{type(e).__name__}: {str(e)[:300]}",
                            "is it an open_clip state dict of the same architecture?") from None
        raise SyfisError(f"cannot load open_clip {spec.name} with weights {spec.pretrained!r}: "
                         f"{type(e).__name__}: {str(e)[:300]} ({OFFLINE_HINT})") from None
    model.eval()
    tokenizer = open_clip.get_tokenizer(spec.name)
    return model, preprocess, tokenizer
