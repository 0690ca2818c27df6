"""Offline, tagged CLIP weights that are not cached fail at once with the hint (issue 15 item 6).

A real `syfis landmarks` process with ``HF_HUB_OFFLINE=1``; the check itself, in-process, with that
variable and with the hub endpoint pointed at a host that never resolves (no network). Before the
check, open_clip spent ~50 s in hub retries.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

HINT = "pass a local checkpoint file to --clip-pretrained"
# Generous: the process also starts Python and imports torch + open_clip (10 s on the shared 2-core
# machine under load); the hub retries this replaces took ~50 s on top of that.
WALL_LIMIT_S = 30.0
CHECK_LIMIT_S = 2.0


def _landmarks(sample_world_full, tmp_path, env: dict) -> tuple[subprocess.CompletedProcess, float]:
    args = [sys.executable, "-m", "syfis.cli.app", "landmarks", "--data-dir", str(sample_world_full.root),
            "--split", "val_seen", "--detector", "clip", "--clip-model", "ViT-B-32", "--clip-pretrained",
            "openai", "--table", str(tmp_path / "t.parquet"), "--workers", "0", "--device", "cpu",
            "--no-progress"]
    start = time.perf_counter()
    done = subprocess.run(args, env=env, capture_output=True, text=True, timeout=120)
    return done, time.perf_counter() - start


def _env(tmp_path, **extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE")}
    # An empty cache: nothing may be found locally, so the hub would be asked.
    env.update(HF_HOME=str(tmp_path / "hf"), XDG_CACHE_HOME=str(tmp_path / "cache"), COLUMNS="300", **extra)
    return env


def test_offline_clip_weights_fail_fast_with_the_hint(sample_world_full, tmp_path):
    env = _env(tmp_path, HF_HUB_OFFLINE="1")
    reason = "HF_HUB_OFFLINE is set"
    done, seconds = _landmarks(sample_world_full, tmp_path, env)
    output = " ".join((done.stdout + done.stderr).split())
    assert done.returncode == 1, output
    assert "come from the Hugging Face Hub on first use" in output and reason in output and HINT in output
    assert "Traceback" not in output
    assert seconds < WALL_LIMIT_S, f"took {seconds:.1f} s"


@pytest.mark.parametrize("offline", ["env", "no_network"])
def test_the_check_itself_takes_under_two_seconds(offline, monkeypatch, tmp_path):
    from syfis.errors import SyfisError
    from syfis.landmarks import clip_model

    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    if offline == "env":
        monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    else:
        monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
        monkeypatch.setenv("HF_ENDPOINT", "https://hub.invalid")
    spec = clip_model.resolve("ViT-B-32", "openai")
    start = time.perf_counter()
    with pytest.raises(SyfisError, match=HINT):
        clip_model.check_weights_available(spec)
    assert time.perf_counter() - start < CHECK_LIMIT_S


def test_weights_in_the_local_hub_cache_are_used_offline(monkeypatch, tmp_path):
    """A cached tag must still load offline: the check passes and only the hub request is skipped."""
    import huggingface_hub.constants

    from syfis.landmarks import clip_model

    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_CACHE", str(tmp_path / "hub"))
    # The hub cache layout: models--ORG--NAME/{refs/main, snapshots/REVISION/FILE}.
    repo = tmp_path / "hub" / "models--timm--vit_base_patch32_clip_224.openai"
    (repo / "refs").mkdir(parents=True)
    (repo / "refs" / "main").write_text("0" * 40)
    snapshot = repo / "snapshots" / ("0" * 40)
    snapshot.mkdir(parents=True)
    spec = clip_model.resolve("ViT-B-32", "openai")
    with pytest.raises(clip_model.SyfisError, match="not in its local cache"):
        clip_model.check_weights_available(spec)
    (snapshot / "open_clip_pytorch_model.bin").write_bytes(b"weights")
    clip_model.check_weights_available(spec)  # no error: open_clip will read the cached file
