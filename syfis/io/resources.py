"""Where the project's curated files live once syfis is installed."""

from __future__ import annotations

import sys
from pathlib import Path

from syfis.errors import DataError


def vocab_dir() -> Path:
    """The ``vocab/`` folder: the source checkout's (editable installs), else the copy a wheel puts
    under ``<prefix>/share/syfis/vocab``."""
    checkout = Path(__file__).resolve().parents[2] / "vocab"  # syfis/io/resources.py -> the checkout
    if checkout.is_dir():
        return checkout
    return Path(sys.prefix) / "share" / "syfis" / "vocab"


def read_stoplist(path: str | Path) -> set[str]:
    """The lower-cased entries of a curated word list (one a line, ``#`` comments and blanks skipped)."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as e:
        raise DataError(path, "", f"cannot read the stop-list: {e}") from None
    return {line.strip().lower() for line in lines if line.strip() and not line.lstrip().startswith("#")}
