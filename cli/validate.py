"""`syfis validate --data-dir DIR`: check graphs, R2R splits, FG-R2R, annotations and view folders."""

from __future__ import annotations

from pathlib import Path

import typer

from syfis.cli.common import console, err_console, overwrite_option

MAX_LISTED = 200


def _relative(file: str, root: Path) -> str:
    try:
        return str(Path(file).relative_to(root))
    except ValueError:
        return file


def register(app: typer.Typer) -> None:
    @app.command("validate")
    def validate(
        data_dir: Path = typer.Option(None, "--data-dir",
                                      help="Data dir (connectivity/, r2r/, ...); default: the sample world."),
        json_out: Path = typer.Option(None, "--json", help="Also write the full report to this JSON file."),
        overwrite: bool = overwrite_option("--json"),
        show_warnings: bool = typer.Option(False, "--warnings", help="List warnings, not just errors."),
        images: bool = typer.Option(False, "--images",
                                    help="Also decode every view image (slow; finds truncated files)."),
    ) -> None:
        """Check a data dir: every graph, R2R-schema split, FG-R2R file, annotation and view folder.

        Prints a summary per file group, then every problem with its file, record and reason.
        Exit status 1 when any error was found.
        """
        from rich.markup import escape
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn
        from rich.table import Table

        from syfis.data.validate import validate_data_dir
        from syfis.io.owners import new_file

        new_file(json_out, "--json", "report.json", overwrite=overwrite)
        if data_dir is None:
            from syfis.sample import default_sample_world

            data_dir = default_sample_world().root
            err_console.print(f"no --data-dir: validating the built-in sample world at {data_dir}")
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                      console=err_console, transient=True) as bar:
            tasks: dict[str, int] = {}

            def progress(group: str, done: int, total: int) -> None:
                if group not in tasks:
                    tasks[group] = bar.add_task(f"checking {group}", total=total)
                bar.update(tasks[group], completed=done)

            report = validate_data_dir(data_dir, progress, images=images)

        root = Path(report.data_dir)
        table = Table(title=f"syfis validate {root}")
        for col in ("file group", "files", "records", "errors", "warnings", "note"):
            table.add_column(col, justify="left" if col in ("file group", "note") else "right",
                             no_wrap=col == "file group", overflow="fold")
        for g in report.groups:
            style = "red" if g.errors else ""
            table.add_row(g.name, str(g.files), str(g.records), str(g.errors), str(g.warnings), g.note,
                          style=style)
        console.print(table)

        listed = report.problems if show_warnings else report.errors
        for p in listed[:MAX_LISTED]:
            colour = "red" if p.is_error else "yellow"
            record = f" [{p.record}]" if p.record else ""
            hint = f" ({p.hint})" if p.hint else ""
            text = escape(f"{_relative(p.file, root)}{record}: {p.reason}{hint}")
            console.print(f"[{colour}]{p.severity}[/] {text}", highlight=False, soft_wrap=True)
        if len(listed) > MAX_LISTED:
            console.print(f"... and {len(listed) - MAX_LISTED} more (write them all with --json FILE)")
        if json_out is not None:
            report.write_json(json_out)
            console.print(f"report written to {json_out}")
        n_err, n_warn = len(report.errors), len(report.warnings)
        if n_err:
            console.print(f"[bold red]{n_err} errors[/], {n_warn} warnings")
            raise typer.Exit(1)
        more = "" if show_warnings or not n_warn else " (list them with --warnings)"
        console.print(f"[bold green]OK[/]: 0 errors, {n_warn} warnings{more}")
