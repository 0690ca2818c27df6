"""`syfis derive r4r|r2r-last` — build the paper's other two benchmarks from an R2R split."""

from __future__ import annotations

from pathlib import Path

import typer

from syfis.cli.common import SyfisGroup, console, open_data_dir, overwrite_option

DATA_HELP = "Data dir with r2r/ and connectivity/ (default: the built-in sample world)."


def _open(data_dir: Path | None):
    data = open_data_dir(data_dir)
    if data_dir is None:
        console.print(f"[yellow]No --data-dir given: deriving from the built-in sample world at {data.root} "
                      "(which ships these files already).[/]", highlight=False, soft_wrap=True)
    return data


def _write(write, records: list[dict], target: Path, option: str, *, named: bool, overwrite: bool) -> None:
    """``write(records, target)``; a default file in the data dir (not ``named`` on the command line)
    that already holds other bytes is refused without --overwrite, the same bytes (a rerun) are fine."""
    from syfis.io.owners import unless_changed

    if named:  # checked by new_file before any work
        write(records, target)
        return
    with unless_changed(target, option, overwrite=overwrite) as path:
        write(records, path)


def _where(target: Path, out: Path | None, name: str, dataset: str) -> str:
    """Where a derived file went, in full: without --out that is inside the data dir, and it says so."""
    if out is not None:
        return str(target.resolve())
    return (f"{target.resolve()} (the data dir's {name} file, where --dataset {dataset} reads it; --out FILE "
            "writes elsewhere)")


def register(app: typer.Typer) -> None:
    derive_app = typer.Typer(cls=SyfisGroup, no_args_is_help=True,
                             help="Derive R4R and R2R-Last from R2R (neither is downloaded: docs/data.md).")

    @derive_app.command("r4r")
    def r4r(
        split: str = typer.Option(..., "--split", help="R2R split to join (train, val_seen, val_unseen)."),
        data_dir: Path = typer.Option(None, "--data-dir", help=DATA_HELP),
        out: Path = typer.Option(None, "--out", help="R4R file (default: DATA/r4r/R4R_<split>.json)."),
        distance_threshold: float = typer.Option(
            3.0, "--distance-threshold", help="Most metres from the first path's goal to the second's start."
        ),
        heading_threshold: float = typer.Option(
            None, "--heading-threshold", help="Most radians of heading change at the join (off by default)."
        ),
        clean_join: bool = typer.Option(
            False, "--clean-join", help="Join the instructions with one blank (the official code adds none)."
        ),
        fg_out: Path = typer.Option(
            None, "--fg-out",
            help="FG-R4R file (default: FGR4R_<split>.json beside --out; written when FG-R2R exists).",
        ),
        overwrite: bool = overwrite_option("--out / --fg-out"),
    ) -> None:
        """Room-for-Room: pairs of R2R paths joined by a shortest path, as the official generator."""
        from syfis.derive.fg import fg_r4r_records, write_fg_r4r
        from syfis.derive.r4r import derive_r4r, read_r2r_for_r4r, write_r4r
        from syfis.io.owners import new_file
        from syfis.world.episodes import read_fgr2r

        new_file(out, "--out", "R4R.json", overwrite=overwrite)
        new_file(fg_out, "--fg-out", "FGR4R.json", overwrite=overwrite)
        data = _open(data_dir)
        fg_file = data.fgr2r_file(split)
        if out is not None and fg_out is None and fg_file.is_file():  # FG-R4R goes beside the named --out
            new_file(out.with_name(f"FG{out.name}"), "--fg-out", "FGR4R.json", overwrite=overwrite)
        graphs = data.graphs()
        source = data.r2r_file(split)
        r2r = read_r2r_for_r4r(source, graphs)
        result = derive_r4r(r2r, graphs, distance_threshold, heading_threshold, None if clean_join else "")
        target = out or data.r4r_file(split)
        _write(write_r4r, result.records, target, "--out", named=out is not None, overwrite=overwrite)
        s = result.summary()
        console.print(
            f"{source.name}: {s['instructions']:,} instructions, {s['paths']:,} paths -> "
            f"{_where(target, out, 'R4R', 'r4r')}\n"
            f"mean distance {s['mean_distance']:.2f} m (shortest {s['mean_shortest_path_distance']:.2f} m), "
            f"mean steps {s['mean_path_steps']:.2f} (shortest {s['mean_shortest_path_steps']:.2f}); pairs "
            f"filtered: {s['distance_filtered']:,} by distance, {s['heading_filtered']:,} by heading, "
            f"{s['unreachable']:,} unreachable",
            highlight=False, soft_wrap=True,
        )
        if fg_file.is_file():
            fg, _problems = read_fgr2r(fg_file)
            records = fg_r4r_records(result.records, fg, {str(r["path_id"]): r["path"] for r in r2r})
            fg_target = fg_out or target.with_name(f"FG{target.name}")
            _write(write_fg_r4r, records, fg_target, "--fg-out", named=out is not None or fg_out is not None,
                   overwrite=overwrite)
            console.print(f"FG-R2R chunks carried onto {len(records):,} paths -> {fg_target.resolve()}",
                          highlight=False)

    @derive_app.command("r2r-last")
    def r2r_last(
        split: str = typer.Option(..., "--split", help="R2R split (train, val_seen, val_unseen, test)."),
        data_dir: Path = typer.Option(None, "--data-dir", help=DATA_HELP),
        out: Path = typer.Option(
            None, "--out", help="R2R-Last file to write (default: DATA/r2r_last/R2R-Last_<split>.json)."
        ),
        overwrite: bool = overwrite_option("--out"),
    ) -> None:
        """R2R-Last: every instruction replaced by its last sentence (instr_ids stay those of R2R)."""
        from syfis.derive.r2r_last import derive_r2r_last, write_r2r_last
        from syfis.errors import ProblemSink
        from syfis.io.jsonio import read_json
        from syfis.io.owners import new_file
        from syfis.world.episodes import parse_episodes

        new_file(out, "--out", "R2R-Last.json", overwrite=overwrite)
        data = _open(data_dir)
        source = data.r2r_file(split)
        r2r = read_json(source)
        parse_episodes(r2r, source, ProblemSink(strict=True))
        records = derive_r2r_last(r2r)
        target = out or data.r2r_last_file(split)
        _write(write_r2r_last, records, target, "--out", named=out is not None, overwrite=overwrite)
        n = sum(len(r["instructions"]) for r in records)
        short = sum(len(t.split()) < 3 for r in records for t in r["instructions"])
        console.print(f"{source.name}: {n:,} instructions ({short:,} last sentences under 3 words) -> "
                      f"{_where(target, out, 'R2R-Last', 'r2r-last')}", highlight=False, soft_wrap=True)

    app.add_typer(derive_app, name="derive")
