from __future__ import annotations

from syfis.io.atomicfile import write_text_atomic


def test_write_text_atomic_creates_the_folder_replaces_and_leaves_no_temporary(tmp_path):
    out = tmp_path / "new" / "dir" / "report.json"
    assert write_text_atomic("first\n", out) == out
    assert write_text_atomic("zweite Fassung ✓\n", out) == out
    assert out.read_text(encoding="utf-8") == "zweite Fassung ✓\n"
    assert sorted(p.name for p in out.parent.iterdir()) == ["report.json"]
