"""Who wrote what in an output folder, so that no verb replaces a file it did not write (docs/cli.md
"Output folders and run folders").

A verb that writes into a folder records the top-level entries it owns in ``.syfis-owners.json`` at the
folder's root (``{"format": 1, "entries": {"data": "build", "README.md": "build", ...}}``; the entry
``"."`` means the whole folder, as for a training run). An entry is the verb's when that record says so,
never because of its name: a ``README.md`` the user wrote beside a build stays the user's, whatever the
flags. Folders written by a syfis older than the record are recognised by the caller's ``legacy`` test.

Also here: the checks every path option shares (a folder where a file is expected, and the reverse),
and the rule of the verbs that write one file (:func:`new_file`): an existing file is never replaced
unless ``--overwrite``.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from syfis.errors import SyfisError

OWNERS_FILE = ".syfis-owners.json"
FORMAT = 1
WHOLE = "."  # the entry that claims the whole folder (a run folder)

Legacy = Callable[[Path, str], bool]  # (folder, entry) -> written by this verb before the record existed


def read_owners(folder: str | Path) -> dict[str, str]:
    """Entry name -> the verb that wrote it; empty when the folder has no (readable) record."""
    try:
        raw = json.loads((Path(folder) / OWNERS_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    entries = raw.get("entries") if isinstance(raw, dict) else None
    return {str(k): str(v) for k, v in entries.items()} if isinstance(entries, dict) else {}


def record_owners(folder: str | Path, verb: str, names: Iterable[str]) -> None:
    """Add ``names`` as ``verb``'s to the folder's record (write-then-rename: never half a file)."""
    folder = Path(folder)
    entries = {**read_owners(folder), **dict.fromkeys(names, verb)}
    tmp = folder / f".{OWNERS_FILE}.{os.getpid()}.tmp"
    try:
        tmp.write_text(json.dumps({"format": FORMAT, "entries": entries}, indent=1) + "\n", encoding="utf-8")
        os.replace(tmp, folder / OWNERS_FILE)
    finally:
        tmp.unlink(missing_ok=True)


def owner_of(folder: str | Path, name: str, legacy: dict[str, Legacy] | None = None) -> str | None:
    """The verb that wrote ``folder/name`` (or the whole folder), or None when none did (the user's)."""
    folder = Path(folder)
    owners = read_owners(folder)
    if name in owners or WHOLE in owners:
        return owners.get(name, owners.get(WHOLE))
    if not owners:
        for verb, test in (legacy or {}).items():
            if test(folder, name):
                return verb
    return None


def entries(folder: Path) -> list[str]:
    """The folder's top-level entries but the ownership record (none when it does not exist)."""
    if not folder.is_dir():
        return []
    return sorted(p.name for p in folder.iterdir() if p.name != OWNERS_FILE
                  and not (p.name.startswith(f".{OWNERS_FILE}.") and p.name.endswith(".tmp")))


def foreign_entries(folder: str | Path, verb: str, legacy: dict[str, Legacy] | None = None) -> list[str]:
    """The top-level entries of ``folder`` that ``verb`` did not write."""
    folder = Path(folder)
    return [name for name in entries(folder) if owner_of(folder, name, legacy) != verb]


def listed(names: list[str], most: int = 3) -> str:
    return ", ".join(names[:most]) + (f" and {len(names) - most} more" if len(names) > most else "")


@contextlib.contextmanager
def claim_folder(folder: str | Path, verb: str, names: Iterable[str], *, overwrite: bool,
                 legacy: dict[str, Legacy] | None = None, option: str = "--out") -> Iterator[None]:
    """Write into ``folder`` as ``verb``, which creates the top-level entries ``names``.

    A folder holding entries ``verb`` did not write is refused unless ``overwrite``; even then those
    entries stay the user's (the verb checks :func:`owner_of` before replacing one). The record is made
    before the verb writes (an interrupted run is still the verb's when rerun) and removed again when
    the verb fails having written nothing.
    """
    folder = Path(folder)
    folder_target(folder, option)
    foreign = foreign_entries(folder, verb, legacy)
    if foreign and not overwrite:
        raise SyfisError(
            f"{folder.resolve()} holds files that `syfis {verb}` did not write ({listed(foreign)}): choose "
            f"a new or empty {option}, or pass --overwrite to write beside them (they are never replaced)")
    created = not folder.exists()
    had_record = (folder / OWNERS_FILE).is_file()
    folder.mkdir(parents=True, exist_ok=True)
    before = set(entries(folder))
    record_owners(folder, verb, [n for n in names if n not in foreign]
                  + [n for n in before if n not in foreign])
    try:
        yield
    except BaseException:
        if not had_record and set(entries(folder)) == before:  # failed having written nothing: no trace
            (folder / OWNERS_FILE).unlink(missing_ok=True)
            if created and not any(folder.iterdir()):
                folder.rmdir()
        raise


def claim_run_folder(folder: str | Path, verb: str, *, resume: bool, overwrite: bool,
                     legacy: dict[str, Legacy] | None = None) -> contextlib.AbstractContextManager:
    """``folder`` as the run folder of one ``verb`` run (a training run: checkpoints, log, events);
    checked at once, then held as the returned context's (:func:`claim_folder`).

    A folder with anything ``verb`` did not write (another verb's run, the user's files) is refused
    whatever the flags: two runs never share a log or TensorBoard events. A folder of an earlier
    ``verb`` run is continued with ``resume``, emptied first with ``overwrite``, and refused otherwise.
    """
    folder = folder_target(folder, "--out")
    names = entries(folder)
    foreign = [n for n in names if owner_of(folder, n, legacy) != verb]
    if foreign:
        others = sorted({o for n in foreign if (o := owner_of(folder, n, legacy))})
        whose = f"a `syfis {others[0]}` run" if len(others) == 1 else "files"
        raise SyfisError(f"{folder} holds {whose} that `syfis {verb}` did not write ({listed(foreign)}): "
                         "a run folder holds one run; choose another --out")
    if names and not resume:
        if not overwrite:
            raise SyfisError(f"{folder} already holds a `syfis {verb}` run ({listed(names)}): pass --resume "
                             "to continue it, --overwrite to replace it, or choose another --out")
        for name in names:  # every one of them this verb's (checked above)
            path = folder / name
            shutil.rmtree(path) if path.is_dir() and not path.is_symlink() else path.unlink(missing_ok=True)
    return claim_folder(folder, verb, [WHOLE], overwrite=False, legacy=legacy)


def check_replaceable(folder: str | Path, name: str, verb: str, option: str = "--out") -> Path:
    """``folder/name`` as a file ``verb`` may (re)write: a file of that name it did not write (the
    user's, or another verb's) is refused, naming the way out. Call :func:`record_owners` once written."""
    folder = folder_target(folder, option)
    target = folder / name
    if target.exists() and owner_of(folder, name) != verb:
        raise SyfisError(f"{target} exists and `syfis {verb}` did not write it: it is never replaced; "
                         f"move it away, or choose another {option}")
    return target


def new_file(path: str | Path | None, option: str, example: str, *, overwrite: bool,
             regenerates: Path | None = None) -> Path | None:
    """``path`` as the one file a verb writes (:func:`file_target`), checked before any work: an
    existing file is refused unless ``overwrite``. ``regenerates``: the verb's default output, a file
    the project commits and the verb rewrites (the ``vocab`` verbs): that one is always replaced.
    ``None`` (an output option not given) passes."""
    if path is None:
        return None
    path = file_target(path, option, example)
    if path.exists() and not overwrite and not (regenerates is not None and _same_path(path, regenerates)):
        raise SyfisError(refused(path, option))
    return path


def refused(path: Path, option: str) -> str:
    """The one line that refuses to replace ``path`` (written with ``option``)."""
    return f"{path} exists and is not replaced: pass --overwrite to replace it, or choose another {option}"


@contextlib.contextmanager
def unless_changed(target: Path, option: str, *, overwrite: bool) -> Iterator[Path]:
    """Where to write ``target`` when rewriting it with the same bytes is fine (a rerun of ``derive``
    into the data dir): ``target`` itself when it is missing or ``overwrite``; else a temporary sibling
    that is dropped on exit, ``target`` kept as it is when the bytes are the same and refused
    (:func:`refused`) when they differ."""
    if overwrite or not target.exists():
        yield target
        return
    tmp = target.with_name(f".{target.name}.{os.getpid()}.new")
    try:
        yield tmp
        if tmp.read_bytes() != target.read_bytes():
            raise SyfisError(refused(target, option))
    finally:
        tmp.unlink(missing_ok=True)


def _same_path(a: Path, b: Path) -> bool:
    return os.path.abspath(a) == os.path.abspath(b) or (a.exists() and b.exists() and os.path.samefile(a, b))


def folder_target(path: str | Path, option: str) -> Path:
    """``path`` as a folder to write into: a file there is an error naming the option."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise SyfisError(f"{option} {path}: is a file, and a folder is expected here: name a folder "
                         "(it is created when missing)")
    return _under_folders(path, option)


def file_target(path: str | Path, option: str, example: str) -> Path:
    """``path`` as a file to write: a folder there is an error naming the option, with ``example`` (a
    file name) as the fix."""
    path = Path(path)
    if path.is_dir():
        raise SyfisError(f"{option} {path}: is a folder, and a file is expected here: name a file, e.g. "
                         f"{option} {path / example}")
    return _under_folders(path, option)


def _under_folders(path: Path, option: str) -> Path:
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise SyfisError(f"{option} {path}: {parent} is a file, not a folder: choose another {option}")
    return path
