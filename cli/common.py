"""Shared pieces of the command line: consoles, error reporting, the data dir or the sample world."""

from __future__ import annotations

from pathlib import Path

import click
import typer
from rich.console import Console
from rich.markup import escape
from typer.core import TyperGroup

from syfis.errors import SyfisError

console = Console()
err_console = Console(stderr=True)


class SyfisGroup(TyperGroup):
    """Reports :class:`SyfisError` as one clear line and exit status 1, without a traceback."""

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except SyfisError as e:
            # escape: "[record 3]" in a message is text, not rich markup
            err_console.print(f"[bold red]error:[/] {escape(str(e))}", highlight=False, soft_wrap=True)
            raise typer.Exit(1) from None  # typer vendors its own click: its Exit, not click's


def open_data_dir(data_dir: Path | None, *, features: bool = False):
    """The ``DataDir`` at ``--data-dir``; without one, the built-in sample world (built once, cached),
    with per-view features when ``features``."""
    from syfis.datadir import DataDir

    if data_dir is not None:
        return DataDir.open(data_dir)
    from syfis.sample import default_sample_world

    return default_sample_world(features=features)

