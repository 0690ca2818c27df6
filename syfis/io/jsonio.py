"""Reading JSON inputs with errors that point at the file and position."""

from __future__ import annotations

import json
import math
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


def finite(obj: Any) -> Any:
    """``obj`` with every non-finite float (inf, nan) replaced by None: standard JSON has no
    ``Infinity``/``NaN``, and readers other than Python's reject them."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    return obj


def dumps_finite(obj: Any, **kwargs: Any) -> str:
    """Standard JSON (never ``Infinity``/``NaN``): non-finite numbers are written as null."""
    return json.dumps(finite(obj), allow_nan=False, **kwargs)
