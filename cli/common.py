"""Shared pieces of the command line: consoles, error reporting, help metavars, the options every compute
verb shares (``--threads``, ``--progress-every``, ``--device``, ``--preset``; docs/cli.md), the data dir
or the sample world."""

from __future__ import annotations

import contextlib
import errno
import os
import re
import sys
from pathlib import Path

import click
import typer
from rich.console import Console
from rich.markup import escape
from typer.core import TyperGroup

from syfis.errors import DataError, SyfisError


class MessageConsole(Console):
    """A console that never cuts a text message: plain strings are printed soft-wrapped (a long path
    stays one piece for a log, a terminal or a copy-paste); tables and other renderables still fit."""

    def print(self, *objects, **kwargs) -> None:
        if "soft_wrap" not in kwargs and objects and all(isinstance(o, str) for o in objects):
            kwargs["soft_wrap"] = True
        super().print(*objects, **kwargs)


console = MessageConsole()
err_console = MessageConsole(stderr=True)


def tidy_help(command: click.Command, ctx: click.Context) -> None:
    """Give every option a metavar that says what to type: none for on/off flags (typer shows ``<bool>``,
    which invites ``--flag true``), ``<path>...`` for repeatable options instead of ``<list[Path]>``."""
    for param in command.get_params(ctx):
        # duck-typed: typer vendors its own click, whose Option is not click.Option
        if getattr(param, "param_type_name", "") != "option" or param.metavar is not None:
            continue
        if param.is_flag:
            param.metavar = ""
        elif getattr(param, "multiple", False):
            shown = re.fullmatch(r"<list\[(\w+)\]>", str(param.display_type(ctx)))
            if shown:
                param.metavar = f"<{shown.group(1).lower()}>..."


# errors of writing where the user pointed: said in one line naming the file, never a traceback
FILE_ERRORS = {errno.EROFS: "the file system is read-only", errno.EACCES: "permission denied",
               errno.EPERM: "not permitted", errno.ENOSPC: "no space left on the device",
               errno.EDQUOT: "disk quota exceeded", errno.ENOTDIR: "a part of the path is a file"}


def file_error_message(e: OSError) -> str:
    what = FILE_ERRORS.get(e.errno or 0, e.strerror)
    fix = ("free space and rerun the same command" if e.errno in (errno.ENOSPC, errno.EDQUOT)
           else "choose a writable location (e.g. another --out) or fix its permissions")
    return f"cannot write {e.filename}: {what} [Errno {e.errno}] ({fix})"


class SyfisGroup(TyperGroup):
    """Reports :class:`SyfisError` as one clear line and exit status 1 (or the error's ``exit_code``),
    without a traceback; tidies every subcommand's help (see :func:`tidy_help`)."""

    def invoke(self, ctx: click.Context):
        try:
            _refuse_empty_paths(self, ctx)
            return super().invoke(ctx)
        except SyfisError as e:
            # escape: "[record 3]" in a message is text, not rich markup
            label = getattr(e, "label", "error")  # e.g. "stopped" for a training loop stopped by a signal
            err_console.print(f"[bold red]{label}:[/] {escape(str(e))}", highlight=False, soft_wrap=True)
            # typer vendors its own click: its Exit, not click's
            raise typer.Exit(getattr(e, "exit_code", 1)) from None
        except OSError as e:
            if e.filename is None or e.errno not in FILE_ERRORS:
                raise
            # a folder the user chose (--out) or the cache cannot be written: the file and the fix
            err_console.print(f"[bold red]error:[/] {escape(file_error_message(e))}", highlight=False,
                              soft_wrap=True)
            raise typer.Exit(1) from None

    def get_command(self, ctx: click.Context, cmd_name: str):
        command = super().get_command(ctx, cmd_name)
        if command is not None:
            tidy_help(command, ctx)
        return command

    def format_help(self, ctx: click.Context, formatter) -> None:
        tidy_help(self, ctx)
        return super().format_help(ctx, formatter)


def _path_options(command) -> set[str]:
    """The option names (``--out``, ``--json`` ...) of ``command`` that take a file or folder."""
    names = set()
    for param in getattr(command, "params", []):
        annotation = getattr(getattr(param, "type_descriptor", None), "annotation", None)
        if annotation is Path or Path in getattr(annotation, "__args__", ()):
            names.update(o for o in param.opts if o.startswith("--"))
    return names


def _refuse_empty_paths(group: click.Group, ctx: click.Context) -> None:
    """``--out ""`` is an error, not the current folder (which is what an empty path means to the OS):
    checked on the raw arguments, since the parsed value is already ``Path(".")``."""
    names = getattr(ctx, "_protected_args", None) or getattr(ctx, "protected_args", None) or []
    command = group.get_command(ctx, names[0]) if names else None
    if command is None or hasattr(command, "commands"):
        return  # a nested group (derive, vocab) checks its own verbs
    paths, args = _path_options(command), list(ctx.args)
    for i, arg in enumerate(args):
        option, eq, value = arg.partition("=")
        if option in paths and ((eq and not value.strip()) or (not eq and i + 1 < len(args)
                                                              and not args[i + 1].strip())):
            raise SyfisError(f"{option} is empty: name a file or folder (an empty path would mean the "
                             "current folder)")


# --- options every compute verb shares (documented once, in docs/cli.md) -------------------------------


def overwrite_option(what: str = "the file"):
    """``--overwrite`` of a verb that writes one file: without it an existing file is refused
    (:func:`syfis.io.owners.new_file`, docs/cli.md "Output folders and run folders")."""
    return typer.Option(False, "--overwrite", help=f"Replace {what} when it exists (refused otherwise).")


def threads_option():
    return typer.Option(0, "--threads", min=0, help="torch CPU threads; 0: auto, no more than the free "
                        "cores (docs/cli.md).")


def progress_option():
    return typer.Option(None, "--progress-every", min=0.001, metavar="<seconds>",
                        help="Seconds between plain progress lines when stdout is not a terminal "
                        "(default $SYFIS_PROGRESS_SECONDS or 30).")


def device_option():
    from syfis.runtime.devices import DEVICE_HELP

    return typer.Option("auto", "--device", help=DEVICE_HELP)


def preset_option():
    from syfis.runtime.devices import PRESET_HELP

    return typer.Option(None, "--preset", help=PRESET_HELP, show_default=False)


def wandb_option():
    return typer.Option(False, "--wandb", help="Also log to Weights & Biases (pip install wandb; project "
                        "$WANDB_PROJECT or syfis). TensorBoard event files are always written to --out.")


def free_cores() -> int:
    """Cores this process may use (its CPU affinity) minus the ones other processes keep busy (the
    1-minute load average), at least 1."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    try:
        busy = os.getloadavg()[0]
    except (AttributeError, OSError):
        busy = 0.0
    return max(1, min(cores, round(cores - busy)))


def default_threads(torch_default: int) -> int:
    """``--threads 0``: $OMP_NUM_THREADS when set (the user chose), else torch's default capped at the
    free cores, so a job on a shared machine does not oversubscribe it (a spinning thread per core turns
    a 0.02 s step into a second)."""
    if os.environ.get("OMP_NUM_THREADS", "").strip():
        return torch_default
    return max(1, min(torch_default, free_cores()))


def setup_compute(threads: int, progress_every: float | None = None, *, torch_verb: bool = True) -> int:
    """Apply ``--threads`` and ``--progress-every``; returns the number of torch threads chosen.

    ``torch_verb=False`` is for verbs that import torch only on some paths (build and landmarks need it
    for CLIP, not for annotations): torch is not imported just to set its threads (1.7 s of a 3 s build);
    the choice goes into ``OMP_NUM_THREADS``, which torch reads when it is first imported.
    """
    from syfis.runtime.progress import set_every_seconds

    set_every_seconds(progress_every)
    if torch_verb or "torch" in sys.modules:
        import torch

        n = threads if threads > 0 else default_threads(torch.get_num_threads())
        torch.set_num_threads(n)
        return n
    n = threads if threads > 0 else default_threads(os.cpu_count() or 1)
    if threads > 0 or not os.environ.get("OMP_NUM_THREADS", "").strip():
        os.environ["OMP_NUM_THREADS"] = str(n)
    return n


SAMPLE_PREFIX = "sample:"  # --data-dir sample:<preset>: a cached sample world of that preset


def open_data_dir(data_dir: Path | None, *, features: bool = False):
    """The ``DataDir`` at ``--data-dir``; without one, the built-in sample world (built once, cached),
    with per-view features when ``features``; ``sample:<preset>`` (e.g. ``sample:ablation``) names a
    preset's cached world (docs/sample_world.md)."""
    from syfis.data.datadir import DataDir

    if data_dir is not None and not str(data_dir).startswith(SAMPLE_PREFIX):
        return DataDir.open(data_dir)
    from syfis.sample import cached_sample_world

    preset = "default" if data_dir is None else str(data_dir)[len(SAMPLE_PREFIX) :]
    return cached_sample_world(preset, features=features)


def r2r_split_file(data_dir: Path | None, split: str) -> Path:
    """The R2R-schema file of ``split`` in the data dir (the sample world without one), or a named error."""
    data = open_data_dir(data_dir)
    path = data.r2r_file(split)
    if not path.is_file():
        raise DataError(path, "", f"no R2R file for split {split!r}",
                        f"splits in {data.root}: {', '.join(data.splits()) or 'none'}")
    return path


@contextlib.contextmanager
def parse_progress(source: Path):
    """A transient bar for a spaCy pass over ``source``; yields the ``on_start`` / ``progress`` callbacks
    the vocabulary builders take (redrawn every 64 texts: the parse, not the bar, should use the CPU)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    with Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                  TimeRemainingColumn(), console=console, transient=True) as bar:
        task = bar.add_task(f"parsing {source.name}", total=None)
        yield {"on_start": lambda n: bar.update(task, total=n),
               "progress": lambda done: bar.update(task, completed=done) if done % 64 == 0 else None}
