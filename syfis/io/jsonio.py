"""Reading JSON inputs with errors that point at the file and position."""

from __future__ import annotations

import codecs
import json
import math
from pathlib import Path
from typing import Any, BinaryIO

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
        raise not_utf8(path, e.start) from None


def not_utf8(path: str | Path, byte: int) -> DataError:
    """The one error for a JSON file that is not UTF-8 text, at the offset of its first bad byte."""
    return DataError(path, f"byte {byte}", "not UTF-8 text (JSON files are UTF-8)",
                     "save it as UTF-8, e.g. iconv -f latin1 -t utf-8 FILE > FILE.utf8, or get it again")


class Utf8Reader:
    """The text of a UTF-8 file read block by block, as :func:`read_json` reads a whole one: a byte-order
    mark is accepted and dropped, and bytes that are not UTF-8 raise :func:`not_utf8` at their offset in
    the file. ``eof`` turns true once the last block was read."""

    def __init__(self, f: BinaryIO, path: str | Path) -> None:
        self._f, self.path = f, path
        self._decoder = codecs.getincrementaldecoder("utf-8")()
        self._offset = 0  # bytes of the file handed to the decoder
        self._first = True
        self.eof = False

    def read(self, size: int) -> str:
        raw = self._f.read(size)
        self.eof = len(raw) < size
        if self._first:
            self._first = False
            if raw.startswith(codecs.BOM_UTF8):  # what Windows editors put first; json.load accepts it
                raw, self._offset = raw[len(codecs.BOM_UTF8):], len(codecs.BOM_UTF8)
        pending = len(self._decoder.getstate()[0])  # bytes of a character cut by the last block
        try:
            text = self._decoder.decode(raw, final=self.eof)
        except UnicodeDecodeError as e:
            raise not_utf8(self.path, self._offset - pending + e.start) from None
        self._offset += len(raw)
        return text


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
