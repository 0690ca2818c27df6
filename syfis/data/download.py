"""``syfis download``: fetch the public R2R data into the data-dir layout, verified and resumable.

Every file of the manifest (:mod:`syfis.data.manifest`) is fetched from
``<base-url>/<repo>/<commit>/<path>`` (raw GitHub by default) into ``<dest>.part``; an interrupted
transfer resumes from the bytes already there with an HTTP Range request; a file gets its final name
(``os.replace``) only after its size and sha256 match. A file already present with the right checksum
is not fetched again.
"""

from __future__ import annotations

import http.client
import json
import os
import urllib.error
import urllib.request
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from syfis.data.datadir import R2R_SPLITS
from syfis.data.manifest import MANIFEST_TSV
from syfis.errors import SyfisError
from syfis.io.atomicfile import write_text_atomic
from syfis.io.hashing import sha256_file

DEFAULT_BASE_URL = "https://raw.githubusercontent.com"
DATASETS = ("r2r", "fgr2r")
CHUNK = 1 << 16
PART_SUFFIX = ".part"

# on_bytes(n): n more bytes of the current file arrived (or were found already on disk).
OnBytes = Callable[[int], None]


class DownloadError(SyfisError):
    """A file could not be fetched or failed its checksum."""

    reason: str = ""  # the network's reason, when the connection failed


@dataclass(frozen=True)
class RemoteFile:
    dataset: str
    dest: str
    repo: str
    commit: str
    path: str
    size: int
    sha256: str

    def url(self, base_url: str = DEFAULT_BASE_URL) -> str:
        return f"{base_url.rstrip('/')}/{self.repo}/{self.commit}/{self.path}"


def parse_manifest(text: str, source: str = "manifest") -> list[RemoteFile]:
    """Rows of ``dataset, dest, repo, commit, path, bytes, sha256`` separated by tabs."""
    files = []
    for n, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.startswith("#"):
            continue
        cells = line.split("\t")
        if len(cells) != 7 or not cells[5].isdigit() or len(cells[6]) != 64:
            raise DownloadError(f"{source} line {n}: expected 7 tab-separated fields "
                                "(dataset, dest, repo, commit, path, bytes, sha256)")
        dataset, dest, repo, commit, path, size, sha = cells
        if Path(dest).is_absolute() or ".." in Path(dest).parts:
            raise DownloadError(f"{source} line {n}: destination {dest!r} must be a relative path")
        files.append(RemoteFile(dataset, dest, repo, commit, path, int(size), sha.lower()))
    return files


def default_manifest() -> list[RemoteFile]:
    return parse_manifest(MANIFEST_TSV, "syfis/data/manifest.py")


DERIVED = {
    "r4r": "syfis derive r4r --split SPLIT --data-dir DIR",
    "r2r-last": "syfis derive r2r-last --split SPLIT --data-dir DIR",
}


def select(files: Iterable[RemoteFile], datasets: Iterable[str]) -> list[RemoteFile]:
    files = list(files)
    wanted = set(datasets)
    known = {f.dataset for f in files}
    unknown = wanted - known
    derived = sorted(unknown & set(DERIVED))
    if derived:
        # nobody distributes them reliably; syfis builds them from R2R (docs/data.md)
        raise DownloadError(f"{derived[0]} is not downloaded: syfis derives it from R2R. Download r2r, "
                            f"then run `{DERIVED[derived[0]]}`")
    if unknown:
        raise DownloadError(f"unknown dataset {sorted(unknown)[0]!r}; available: {', '.join(sorted(known))}")
    return [f for f in files if f.dataset in wanted]


class _Interrupted(Exception):
    """The connection ended before the file was complete; the .part file keeps what arrived."""

    def __init__(self, url: str, reason: str) -> None:
        super().__init__(f"{url}: {reason}")
        self.reason = reason


def _transfer(url: str, part: Path, size: int, timeout: float, on_bytes: OnBytes | None) -> None:
    """Append the missing bytes of ``url`` to ``part`` (HTTP Range when some are already there)."""
    offset = part.stat().st_size if part.exists() else 0
    request = urllib.request.Request(url, headers={"User-Agent": "syfis-download"})
    if offset:
        request.add_header("Range", f"bytes={offset}-")
    try:
        response = urllib.request.urlopen(request, timeout=timeout)
    except urllib.error.HTTPError as e:
        if e.code == 416:  # nothing left to send: the .part is complete or longer than the file
            return
        if e.code >= 500:  # the server's trouble, usually passing
            raise _Interrupted(url, f"HTTP {e.code} {e.reason}") from None
        raise DownloadError(f"{url}: HTTP {e.code} {e.reason}") from None
    except (urllib.error.URLError, OSError) as e:
        raise _Interrupted(url, str(getattr(e, "reason", e))) from None
    with response:
        if offset and response.status != 206:
            offset = 0  # the server ignored the Range header: start over
        expected = size - offset
        received = 0
        with part.open("ab" if offset else "wb") as out:
            try:
                while True:
                    block = response.read(CHUNK)
                    if not block:
                        break
                    out.write(block)
                    received += len(block)
                    if on_bytes:
                        on_bytes(len(block))
            except (http.client.HTTPException, OSError) as e:
                raise _Interrupted(url, f"connection lost after {offset + received} bytes ({e})") from None
            finally:
                out.flush()
                os.fsync(out.fileno())
        if received < expected:
            raise _Interrupted(url, f"connection closed after {offset + received} of {size} bytes")


def fetch(file: RemoteFile, root: Path, base_url: str = DEFAULT_BASE_URL, retries: int = 3,
          timeout: float = 60.0, on_bytes: OnBytes | None = None) -> str:
    """Make ``root/file.dest`` a verified copy; returns "present", "downloaded" or "resumed".

    Raises :class:`DownloadError` when the file cannot be fetched within ``retries`` resumptions or its
    checksum is wrong (the bad bytes are deleted so the next run starts clean).
    """
    final = root / file.dest
    part = final.with_name(final.name + PART_SUFFIX)
    if final.is_file() and final.stat().st_size == file.size and sha256_file(final) == file.sha256:
        part.unlink(missing_ok=True)  # left over from an older interrupted run
        if on_bytes:
            on_bytes(file.size)
        return "present"
    final.parent.mkdir(parents=True, exist_ok=True)
    if part.exists() and part.stat().st_size > file.size:
        part.unlink()
    resumed = part.exists() and part.stat().st_size > 0
    if resumed and on_bytes:
        on_bytes(part.stat().st_size)
    url = file.url(base_url)
    for attempt in range(retries + 1):
        try:
            if not part.exists() or part.stat().st_size < file.size:
                _transfer(url, part, file.size, timeout, on_bytes)
            break
        except _Interrupted as e:
            if attempt == retries:
                have = part.stat().st_size if part.exists() else 0
                error = DownloadError(f"{file.dest}: {e}; {have} of {file.size} bytes kept in {part.name}, "
                                      "run the same command again to resume")
                error.reason = e.reason  # what the CLI groups failures by (offline: all alike)
                raise error from None
            resumed = True
    got_size = part.stat().st_size if part.exists() else 0
    got_sha = sha256_file(part) if part.exists() else "none"
    if got_size != file.size or got_sha != file.sha256:
        part.unlink(missing_ok=True)
        raise DownloadError(
            f"{file.dest}: checksum mismatch for {url}: expected sha256 {file.sha256} ({file.size} bytes), "
            f"got {got_sha} ({got_size} bytes); the corrupt copy was deleted, run again to retry")
    os.replace(part, final)
    return "resumed" if resumed else "downloaded"


@dataclass
class DownloadResult:
    counts: dict[str, int]
    failures: list[str]
    derived: list[str]
    # the network reason of each failure that has one ("" for checksum and HTTP 4xx errors)
    reasons: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures


def download(files: list[RemoteFile], root: str | Path, base_url: str = DEFAULT_BASE_URL, retries: int = 3,
             timeout: float = 60.0, on_file: Callable[[RemoteFile], None] | None = None,
             on_bytes: OnBytes | None = None) -> DownloadResult:
    """Fetch every file (continuing past failures), then derive ``r2r/split_scans.json``."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    counts = {"present": 0, "downloaded": 0, "resumed": 0, "failed": 0}
    failures: list[str] = []
    reasons: list[str] = []
    for file in files:
        if on_file:
            on_file(file)
        try:
            counts[fetch(file, root, base_url, retries, timeout, on_bytes)] += 1
        except DownloadError as e:
            counts["failed"] += 1
            failures.append(str(e))
            reasons.append(getattr(e, "reason", ""))
    derived = []
    if write_split_scans(root):
        derived.append("r2r/split_scans.json")
    return DownloadResult(counts, failures, derived, reasons)


def split_scans(root: Path) -> dict[str, list[str]] | None:
    """{split: sorted scans} of the R2R files under ``root/r2r``, or None unless all four are there."""
    out = {}
    for split in R2R_SPLITS:
        path = root / "r2r" / f"R2R_{split}.json"
        if not path.is_file():
            return None
        with path.open("rb") as fh:
            out[split] = sorted({rec["scan"] for rec in json.load(fh)})
    return out


def write_split_scans(root: Path) -> bool:
    scans = split_scans(root)
    if scans is None:
        return False
    write_text_atomic(json.dumps(scans, indent=1), root / "r2r" / "split_scans.json")
    return True
