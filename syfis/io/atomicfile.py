"""Whole-file text writes that a reader never sees half done: a temporary name, then ``os.replace``."""

from __future__ import annotations

import os
from pathlib import Path


def write_text_atomic(text: str, out: str | Path) -> Path:
    """Write ``text`` (UTF-8) to ``out``, creating its folder; an interrupted write leaves ``out.tmp``."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, out)
    return out
