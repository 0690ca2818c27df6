"""Where the project's curated files live once syfis is installed."""

from __future__ import annotations

import sys
from pathlib import Path


def vocab_dir() -> Path:
    """The ``vocab/`` folder: the source checkout's (editable installs), else the copy a wheel puts
    under ``<prefix>/share/syfis/vocab``."""
    checkout = Path(__file__).resolve().parent.parent / "vocab"
    if checkout.is_dir():
        return checkout
    return Path(sys.prefix) / "share" / "syfis" / "vocab"
