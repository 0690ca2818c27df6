from __future__ import annotations

import hashlib

from syfis.io.hashing import sha256_file


def test_sha256_file_reads_in_blocks_and_matches_the_whole_file_digest(tmp_path):
    body = bytes(range(256)) * 41  # not a multiple of the block size
    path = tmp_path / "f.bin"
    path.write_bytes(body)
    assert sha256_file(path, block_size=1000) == hashlib.sha256(body).hexdigest()
    empty = tmp_path / "empty"
    empty.write_bytes(b"")
    assert sha256_file(empty) == "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
