"""Content digests of files (shard checksums, download checks)."""

from __future__ import annotations

import hashlib
from pathlib import Path


def sha256_file(path: str | Path, block_size: int = 1 << 20) -> str:
    """The hex sha256 of a file's bytes, read in blocks so large files never sit in memory whole."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(block_size), b""):
            digest.update(block)
    return digest.hexdigest()
