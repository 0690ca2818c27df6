"""Whole-file text writes that a reader never sees half done: a temporary name, then ``os.replace``."""

from __future__ import annotations

import os
from pathlib import Path


def write_text_atomic(text: str, out: str | Path) -> Path:
    """Write ``text`` (UTF-8) to ``out``, creating its folder; a killed write leaves ``out.tmp``, a
    failed one (``out`` a folder, a full disk) nothing."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, out)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise
    return out
