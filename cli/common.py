"""Shared pieces of the command line: consoles, error reporting, verbs that have not landed."""

from __future__ import annotations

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


def not_landed(verb: str, issue: int, help_text: str):
    """A ``register`` for a verb whose stage has not landed: it says so in one line and exits 2."""

    def register(app: typer.Typer) -> None:
        @app.command(verb, help=f"{help_text} [not available yet: issue #{issue}]",
                     context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
        def command(ctx: typer.Context) -> None:
            err_console.print(f"syfis {verb}: not available yet — this stage lands with issue #{issue}.")
            raise typer.Exit(2)

    return register
