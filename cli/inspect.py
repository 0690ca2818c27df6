"""`syfis inspect` — summarise, validate, sample and report on a built SyFiS dataset."""

from __future__ import annotations

from pathlib import Path

import typer

from syfis.cli.common import console, err_console, overwrite_option


def register(app: typer.Typer) -> None:
    @app.command("inspect")
    def inspect(
        out: Path = typer.Argument(..., help="The --out folder of `syfis build` (holds data/ and meta/)."),
        split: str | None = typer.Option(None, "--split", help="Only this split (default: all splits)."),
        json_file: Path | None = typer.Option(
            None, "--json", help="Also write the numbers to this JSON file."
        ),
        validate: bool = typer.Option(
            False,
            "--validate",
            help="Check shards, checksums, counts, types and "
            "values against meta/info.json; exit 1 listing every problem.",
        ),
        samples: int = typer.Option(0, "--samples", min=0, help="Print N sampled steps (deterministic)."),
        where: str | None = typer.Option(
            None,
            "--where",
            help="Filter the sampled steps, e.g. "
            "'category=UP', 'landmark=oven,fallback=false', 'scan=X AND step>=2'.",
        ),
        viewpoint: str | None = typer.Option(
            None,
            "--viewpoint",
            help="Make a step at this viewpoint the first sampled one (when the selection has one).",
        ),
        seed: int = typer.Option(0, "--seed", help="Seed of the sample."),
        html: Path | None = typer.Option(None, "--html", help="Write a self-contained HTML report here."),
        overwrite: bool = overwrite_option("--json / --html"),
        views: list[Path] | None = typer.Option(
            None,
            "--views",
            help="View images <scan>/<viewpoint>[_rgb]/<ix>.jpg for the report's step cards (repeatable).",
        ),
        mentions: str | None = typer.Option(
            None,
            "--mentions",
            help="For steps whose R2R instruction mentions "
            "this word, which positive landmarks SyFiS produced.",
        ),
        data_dir: Path | None = typer.Option(
            None,
            "--data-dir",
            help="The data dir the build read, for instruction text (R2R, FG-R2R) and view images.",
        ),
        top: int = typer.Option(15, "--top", min=1, help="How many landmarks/verbs the top lists show."),
    ) -> None:
        """Summarise a built SyFiS dataset; optionally validate it, sample steps, write an HTML report.

        The summary covers the chosen split(s); --where and --viewpoint only choose the sampled steps.
        """
        from syfis.builder.rebuild import rebuild_command
        from syfis.inspect.run import InspectRequest, run_inspect
        from syfis.io.owners import new_file

        new_file(json_file, "--json", "report.json", overwrite=overwrite)  # before any work
        new_file(html, "--html", "report.html", overwrite=overwrite)

        request = InspectRequest(
            out=out,
            split=split,
            json_file=json_file,
            validate=validate,
            samples=samples,
            where=where,
            viewpoint=viewpoint,
            seed=seed,
            html=html,
            views=list(views or []),
            mentions=mentions,
            data_dir=data_dir,
            top=top,
            rebuild_command=rebuild_command,
        )
        ok = run_inspect(request, console, err_console)
        if not ok:
            raise typer.Exit(1)
