"""Where the project's curated files live once syfis is installed."""

from __future__ import annotations

import json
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


def read_vocab_text(path: str | Path | None, default_name: str, what: str, fix: str) -> tuple[Path, str]:
    """The text of a curated file: ``path``, or the committed ``vocab/<default_name>`` when None; a file
    that cannot be read is a :class:`DataError` naming the ``what`` and the ``fix``."""
    path = Path(path) if path is not None else vocab_dir() / default_name
    try:
        return path, path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise DataError(path, "", f"cannot read the {what}: {e}", fix) from None


def read_vocab_json(path: str | Path | None, default_name: str, what: str, fix: str) -> tuple[Path, object]:
    """:func:`read_vocab_text`, parsed as JSON (malformed JSON is the same error)."""
    path, text = read_vocab_text(path, default_name, what, fix)
    try:
        return path, json.loads(text)
    except json.JSONDecodeError as e:
        raise DataError(path, "", f"cannot read the {what}: {e}", fix) from None


def read_stoplist(path: str | Path) -> set[str]:
    """The lower-cased entries of a curated word list (one a line, ``#`` comments and blanks skipped)."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as e:
        raise DataError(path, "", f"cannot read the stop-list: {e}") from None
    return {line.strip().lower() for line in lines if line.strip() and not line.lstrip().startswith("#")}
