"""Reading JSON inputs with errors that point at the file and position."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from syfis.errors import DataError


def read_json(path: str | Path) -> Any:
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "", "file not found", "check --data-dir and the file name")
    try:
        with path.open("rb") as f:
            return json.load(f)
    except json.JSONDecodeError as e:
        raise DataError(
            path, f"line {e.lineno} column {e.colno}", f"malformed JSON: {e.msg}",
            "the file is truncated or corrupt: get it again, e.g. with `syfis download r2r`",
        ) from None
    except UnicodeDecodeError as e:
        raise DataError(path, f"byte {e.start}", "not UTF-8 text", "the file is corrupt") from None
