"""`syfis download r2r --to DIR`: fetch the public connectivity graphs and R2R splits, verified."""

from __future__ import annotations

from pathlib import Path

import typer

from syfis.cli.common import console, err_console

GROUP_AT = 3  # this many files failing for the same network reason are reported as one line


def failure_lines(failures: list[str], reasons: list[str], base_url: str) -> list[str]:
    """One line per failure, except that files failing for the same network reason (offline: every file)
    are one line with their count and the first of them."""
    from collections import Counter

    common = {r for r, n in Counter(r for r in reasons if r).items() if n >= GROUP_AT}
    lines, grouped = [], set()
    for line, reason in zip(failures, reasons or [""] * len(failures), strict=True):
        if reason not in common:
            lines.append(line)
        elif reason not in grouped:
            grouped.add(reason)
            n = reasons.count(reason)
            lines.append(f"{n} files could not be fetched from {base_url}: {reason} (first: "
                         f"{line.split(': ', 1)[0]}); check the network connection or --base-url, then run "
                         "the same command again to resume")
    return lines


def register(app: typer.Typer) -> None:
    @app.command("download")
    def download(
        dataset: str = typer.Argument(..., help="What to fetch: r2r (90 connectivity graphs, scans.txt, "
                                                "the four R2R splits)."),
        to: Path = typer.Option(..., "--to", help="Data dir to fill (created if missing)."),
        include: list[str] = typer.Option([], "--include",
                                          help="Also fetch another public dataset: fgr2r (FG-R2R val_seen)."),
        base_url: str = typer.Option("https://raw.githubusercontent.com", "--base-url",
                                     help="Host serving <repo>/<commit>/<path> (a mirror)."),
        retries: int = typer.Option(3, "--retries", min=0,
                                    help="Resumptions per file after a lost connection."),
        timeout: float = typer.Option(60.0, "--timeout", help="Seconds to wait on a silent connection."),
        manifest: Path = typer.Option(None, "--manifest", hidden=True,
                                      help="A TSV manifest to use instead of the built-in one."),
    ) -> None:
        """Download the public R2R data into DIR with sha256 checks; rerun to resume or repair.

        Files go to DIR/connectivity/ and DIR/r2r/ (the layout `syfis validate` and every stage read).
        Partial files are kept as <name>.part and resumed; a file takes its final name only after its
        checksum matches. R2R and Matterport3D data are under the Matterport3D non-commercial terms.
        """
        from rich.markup import escape
        from rich.progress import (
            BarColumn,
            DownloadColumn,
            Progress,
            TextColumn,
            TimeRemainingColumn,
            TransferSpeedColumn,
        )

        from syfis.data.download import DownloadError, default_manifest, parse_manifest, select
        from syfis.data.download import download as run_download

        if manifest is not None:
            if not manifest.is_file():
                raise DownloadError(f"manifest {manifest} not found")
            files = parse_manifest(manifest.read_text(encoding="utf-8"), str(manifest))
        else:
            files = default_manifest()
        files = select(files, [dataset, *include])
        total = sum(f.size for f in files)
        with Progress(TextColumn("{task.description}"), BarColumn(), DownloadColumn(), TransferSpeedColumn(),
                      TimeRemainingColumn(), console=err_console, transient=True) as bar:
            task = bar.add_task("downloading", total=total)
            result = run_download(
                files, to, base_url=base_url, retries=retries, timeout=timeout,
                on_file=lambda f: bar.update(task, description=Path(f.dest).name),
                on_bytes=lambda n: bar.advance(task, n))
        c = result.counts
        console.print(f"{len(files)} files ({total / 1e6:.1f} MB) in {to}: {c['downloaded']} downloaded, "
                      f"{c['resumed']} resumed, {c['present']} already present, {c['failed']} failed",
                      soft_wrap=True, highlight=False)
        for name in result.derived:
            console.print(f"derived {name}")
        for line in failure_lines(result.failures, result.reasons, base_url):
            err_console.print(f"[bold red]error:[/] {escape(line)}", highlight=False, soft_wrap=True)
        if not result.ok:
            raise typer.Exit(1)
        console.print(f"[bold green]OK[/]: check it with `syfis validate --data-dir {to}`", soft_wrap=True)
