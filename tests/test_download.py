"""`syfis download` against a loopback HTTP server the test runs: verified, resumable, atomic."""

from __future__ import annotations

import hashlib
import json
import random
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest
from conftest import run_cli

from syfis.data.download import DownloadError, default_manifest, fetch, parse_manifest, select, split_scans
from syfis.data.manifest import SPLIT_SCANS_SHA256


class FileServer:
    """Serves ``files`` (URL path -> bytes) with ``Range: bytes=N-`` support.

    ``cut_once[path] = n`` sends only the first n bytes of the next response for ``path`` and drops the
    connection; ``ignore_range`` answers every request with the whole file (200).
    """

    def __init__(self, files: dict[str, bytes]) -> None:
        self.files = files
        self.cut_once: dict[str, int] = {}
        self.ignore_range = False
        self.log: list[tuple[str, str | None]] = []
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):  # keep test output quiet
                pass

            def do_GET(self):
                rng = self.headers.get("Range")
                server.log.append((self.path, rng))
                body = server.files.get(self.path)
                if body is None:
                    self.send_error(404, "Not Found")
                    return
                start = 0
                if rng and not server.ignore_range:
                    assert rng.startswith("bytes=") and rng.endswith("-"), rng
                    start = int(rng[len("bytes="):-1])
                    if start >= len(body):
                        self.send_response(416)
                        self.send_header("Content-Range", f"bytes */{len(body)}")
                        self.send_header("Content-Length", "0")
                        self.end_headers()
                        return
                    self.send_response(206)
                    self.send_header("Content-Range", f"bytes {start}-{len(body) - 1}/{len(body)}")
                else:
                    self.send_response(200)
                payload = body[start:]
                self.send_header("Content-Length", str(len(payload)))
                self.end_headers()
                cut = server.cut_once.pop(self.path, None)
                if cut is not None:
                    self.wfile.write(payload[:cut])
                    self.wfile.flush()
                    self.close_connection = True
                    return
                self.wfile.write(payload)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.base_url = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        self.thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.02},
                                       daemon=True)

    def __enter__(self) -> FileServer:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


def r2r_bytes(split: str, scans: list[str]) -> bytes:
    return json.dumps([{"scan": s, "path_id": i, "path": ["a"], "heading": 0.0,
                        "instructions": [f"{split} {i}"]} for i, s in enumerate(scans)]).encode()


@pytest.fixture
def world(tmp_path):
    """Files, their manifest (in the built-in format) and a server for them."""
    rng = random.Random(7)
    contents = {
        "connectivity/house_connectivity.json": rng.randbytes(300_000),  # several read chunks
        "connectivity/scans.txt": b"house\n",
        "r2r/R2R_train.json": r2r_bytes("train", ["house", "flat"]),
        "r2r/R2R_val_seen.json": r2r_bytes("val_seen", ["house"]),
        "r2r/R2R_val_unseen.json": r2r_bytes("val_unseen", ["villa"]),
        "r2r/R2R_test.json": r2r_bytes("test", ["castle", "attic"]),
        "fgr2r/FGR2R_val_seen.json": b"[]",
    }
    rows, served = [], {}
    for dest, body in contents.items():
        dataset = "fgr2r" if dest.startswith("fgr2r") else "r2r"
        repo_path = f"data/{Path(dest).name}"
        rows.append("\t".join([dataset, dest, "someone/some-repo", "0123abcd", repo_path, str(len(body)),
                               hashlib.sha256(body).hexdigest()]))
        served[f"/someone/some-repo/0123abcd/{repo_path}"] = body
    manifest = tmp_path / "manifest.tsv"
    manifest.write_text("\n".join(rows) + "\n")
    with FileServer(served) as server:
        yield {"contents": contents, "manifest": manifest, "server": server, "out": tmp_path / "data"}


def cli(world, *extra):
    return run_cli("download", "r2r", "--to", world["out"], "--base-url", world["server"].base_url,
                   "--manifest", world["manifest"], *extra)


def url_path(dest: str) -> str:
    return f"/someone/some-repo/0123abcd/data/{Path(dest).name}"


def assert_complete(world, datasets=("r2r",)):
    for dest, body in world["contents"].items():
        target = world["out"] / dest
        if dest.startswith("fgr2r") and "fgr2r" not in datasets:
            assert not target.exists()
            continue
        assert target.read_bytes() == body, dest
    assert not list(world["out"].rglob("*.part"))


def test_download_verify_and_skip_present_files(world):
    result = cli(world)
    assert result.exit_code == 0, result.output
    assert "6 downloaded" in result.output and "0 failed" in result.output
    assert_complete(world)
    # split_scans.json is derived from the four splits, in R2R split order
    assert json.loads((world["out"] / "r2r" / "split_scans.json").read_text()) == {
        "train": ["flat", "house"], "val_seen": ["house"], "val_unseen": ["villa"],
        "test": ["attic", "castle"]}
    requests = len(world["server"].log)
    again = cli(world)
    assert again.exit_code == 0 and "6 already present" in again.output
    assert len(world["server"].log) == requests  # nothing fetched again


def test_include_fgr2r(world):
    result = cli(world, "--include", "fgr2r")
    assert result.exit_code == 0, result.output
    assert_complete(world, datasets=("r2r", "fgr2r"))


def test_interrupted_download_keeps_a_part_file_and_resumes_with_range(world):
    dest = "connectivity/house_connectivity.json"
    world["server"].cut_once[url_path(dest)] = 123_456
    first = cli(world, "--retries", "0")
    assert first.exit_code == 1
    assert dest in first.output and "run the same command again to resume" in first.output
    final = world["out"] / dest
    assert not final.exists()  # never a half-written file under the final name
    part = final.with_name(final.name + ".part")
    assert part.stat().st_size == 123_456
    second = cli(world)
    assert second.exit_code == 0, second.output
    assert "1 resumed" in second.output and "5 already present" in second.output
    assert (url_path(dest), "bytes=123456-") in world["server"].log
    assert_complete(world)


def test_lost_connection_is_resumed_within_one_run(world):
    dest = "connectivity/house_connectivity.json"
    world["server"].cut_once[url_path(dest)] = 70_000
    result = cli(world, "--retries", "1")
    assert result.exit_code == 0, result.output
    assert (url_path(dest), "bytes=70000-") in world["server"].log
    assert_complete(world)


def test_server_that_ignores_range_still_gives_a_correct_file(world):
    dest = "connectivity/house_connectivity.json"
    world["server"].cut_once[url_path(dest)] = 50_000
    world["server"].ignore_range = True
    result = cli(world, "--retries", "2")
    assert result.exit_code == 0, result.output
    assert_complete(world)


def test_corrupted_file_is_detected_reported_and_not_kept(world):
    dest = "r2r/R2R_val_seen.json"
    good = world["contents"][dest]
    bad = good.replace(b"house", b"h0use")
    world["server"].files[url_path(dest)] = bad
    result = cli(world)
    assert result.exit_code == 1
    out = " ".join(result.output.split())  # rich may wrap the long line
    assert dest in out and "checksum mismatch" in out
    assert f"expected sha256 {hashlib.sha256(good).hexdigest()}" in out
    assert f"got {hashlib.sha256(bad).hexdigest()}" in out
    assert not (world["out"] / dest).exists()
    assert not (world["out"] / (dest + ".part")).exists()
    assert (world["out"] / "r2r" / "R2R_train.json").read_bytes() == world["contents"]["r2r/R2R_train.json"]


def test_a_damaged_local_copy_is_replaced(world):
    assert cli(world).exit_code == 0
    target = world["out"] / "connectivity" / "scans.txt"
    target.write_bytes(b"edited by hand\n")
    result = cli(world)
    assert result.exit_code == 0 and "1 downloaded" in result.output
    assert_complete(world)


def test_missing_remote_file_is_a_clear_error(world, tmp_path):
    dest = "connectivity/scans.txt"
    del world["server"].files[url_path(dest)]
    result = cli(world)
    assert result.exit_code == 1
    assert "HTTP 404" in result.output and "scans.txt" in result.output


def test_fetch_returns_what_it_did(world):
    files = select(parse_manifest(world["manifest"].read_text()), ["r2r"])
    base = world["server"].base_url
    assert fetch(files[1], world["out"], base) == "downloaded"
    assert fetch(files[1], world["out"], base) == "present"
    with pytest.raises(DownloadError, match="unknown dataset 'reverie'"):
        select(files, ["reverie"])


def test_bad_manifest_rows_are_rejected():
    with pytest.raises(DownloadError, match="line 1: expected 7 tab-separated fields"):
        parse_manifest("r2r\tx.json\trepo\n")
    with pytest.raises(DownloadError, match="must be a relative path"):
        parse_manifest("\t".join(["r2r", "../x", "o/r", "c", "p", "1", "a" * 64]))


def test_built_in_manifest_lists_the_public_r2r_files():
    files = select(default_manifest(), ["r2r"])
    dests = {f.dest for f in files}
    assert len(files) == 95
    assert sum(d.endswith("_connectivity.json") for d in dests) == 90
    splits = {f"r2r/R2R_{s}.json" for s in ("train", "val_seen", "val_unseen", "test")}
    assert {"connectivity/scans.txt", *splits} <= dests
    graph = next(f for f in files if f.dest == "connectivity/17DRP5sb8fy_connectivity.json")
    assert graph.url() == ("https://raw.githubusercontent.com/peteanderson80/Matterport3DSimulator/"
                           "589d091b111333f9e9f9d6cfd021b2eb68435925/"
                           "connectivity/17DRP5sb8fy_connectivity.json")


@pytest.mark.shared_data
def test_built_in_checksums_match_the_reference_copy(shared_data):
    for f in default_manifest():
        path = shared_data / f.dest
        assert path.stat().st_size == f.size, f.dest
        assert hashlib.sha256(path.read_bytes()).hexdigest() == f.sha256, f.dest
    derived = json.dumps(split_scans(shared_data), indent=1).encode()
    assert hashlib.sha256(derived).hexdigest() == SPLIT_SCANS_SHA256


@pytest.mark.shared_data
def test_download_r2r_end_to_end_then_validate(shared_data, tmp_path):
    # Serve the reference copy at the manifest's <repo>/<commit>/<path> URLs: the built-in manifest,
    # the real layout, and `syfis validate` on the result.
    files = select(default_manifest(), ["r2r"])
    served = {f"/{f.repo}/{f.commit}/{f.path}": (shared_data / f.dest).read_bytes() for f in files}
    out = tmp_path / "data"
    with FileServer(served) as server:
        result = run_cli("download", "r2r", "--to", out, "--base-url", server.base_url)
    assert result.exit_code == 0, result.output
    assert "95 downloaded" in " ".join(result.output.split())
    derived = out / "r2r" / "split_scans.json"
    assert derived.read_bytes() == (shared_data / "r2r" / "split_scans.json").read_bytes()
    checked = run_cli("validate", "--data-dir", out)
    assert checked.exit_code == 0, checked.output
    assert "OK: 0 errors" in checked.output
