"""Offline, tagged CLIP weights that are not cached fail at once with the hint (issue 15 item 6).

A real `syfis landmarks` process with ``HF_HUB_OFFLINE=1``; the check itself, in-process, with that
variable and with the hub endpoint pointed at a host that never resolves (no network). Before the
check, open_clip spent ~50 s in hub retries. "At once" is asserted as *no request at all*: the process's
hub endpoint and HTTP(S) proxies point at a loopback server that records what it is asked, and it must be
asked nothing. A wall-time limit on a subprocess measured the machine's load instead (64.8 s at load 15);
speed targets are the benchmarks' job.
"""

from __future__ import annotations

import os
import socketserver
import subprocess
import sys
import threading
import time

import pytest

HINT = "pass a local checkpoint file to --clip-pretrained"
# In-process, no interpreter start or torch import: the check reads the local cache (milliseconds), so
# this bound is ~1000x its cost and only trips on a network wait (the probe's own timeout is 1.5 s).
CHECK_LIMIT_S = 2.0


class _Recorder(socketserver.ThreadingTCPServer):
    """A loopback server that records the first line of every request (GET, HEAD, CONNECT) and hangs up."""

    daemon_threads = True

    def __init__(self) -> None:
        self.requests: list[str] = []
        super().__init__(("127.0.0.1", 0), _RecordLine)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.server_address[1]}"


class _RecordLine(socketserver.StreamRequestHandler):
    def handle(self) -> None:
        self.server.requests.append(self.rfile.readline(4096).decode("latin-1").strip())


@pytest.fixture
def recorder():
    server = _Recorder()
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield server
    server.shutdown()
    server.server_close()


def _landmarks(sample_world_full, tmp_path, env: dict) -> subprocess.CompletedProcess:
    args = [sys.executable, "-m", "syfis.cli.app", "landmarks", "--data-dir", str(sample_world_full.root),
            "--split", "val_seen", "--detector", "clip", "--clip-model", "ViT-B-32", "--clip-pretrained",
            "openai", "--table", str(tmp_path / "t.parquet"), "--workers", "0", "--device", "cpu",
            "--no-progress"]
    return subprocess.run(args, env=env, capture_output=True, text=True, timeout=300)


def _env(tmp_path, **extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE")}
    # An empty cache: nothing may be found locally, so the hub would be asked.
    env.update(HF_HOME=str(tmp_path / "hf"), XDG_CACHE_HOME=str(tmp_path / "cache"), COLUMNS="300", **extra)
    return env


def test_offline_clip_weights_fail_fast_with_the_hint(sample_world_full, tmp_path, recorder):
    # Every way out of the process leads to the recorder: the hub endpoint and the proxies that
    # requests / httpx / urllib honour (no NO_PROXY, so loopback-only exemptions cannot apply elsewhere).
    env = {k: v for k, v in _env(tmp_path, HF_HUB_OFFLINE="1").items() if k.lower() != "no_proxy"}
    env.update({name: recorder.url for name in ("HF_ENDPOINT", "HTTP_PROXY", "HTTPS_PROXY", "ALL_PROXY",
                                                "http_proxy", "https_proxy", "all_proxy")})
    reason = "HF_HUB_OFFLINE is set"
    done = _landmarks(sample_world_full, tmp_path, env)
    output = " ".join((done.stdout + done.stderr).split())
    assert done.returncode == 1, output
    assert "come from the Hugging Face Hub on first use" in output and reason in output and HINT in output
    assert "Traceback" not in output
    assert recorder.requests == [], "the hub (or another host) was asked before failing"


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
