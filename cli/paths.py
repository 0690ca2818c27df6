"""`syfis paths` — sample augmentation trajectories from the graphs into an R2R-format file."""

from __future__ import annotations

from pathlib import Path

import typer

from syfis.cli.common import console, overwrite_option


def register(app: typer.Typer) -> None:
    @app.command("paths")
    def paths(
        num: int = typer.Option(..., "--num", help="How many trajectories to sample."),
        out: Path = typer.Option(..., "--out", help="R2R-format JSON file to write."),
        split: str = typer.Option("train", "--split", help="Whose scans to sample on (augmentation: train)."),
        data_dir: Path = typer.Option(
            None, "--data-dir", help="Data dir (default: the built-in sample world)."
        ),
        seed: int = typer.Option(0, "--seed", help="Seed of the draws."),
        min_moves: int = typer.Option(4, "--min-moves", help="Fewest moves of a path."),
        max_moves: int = typer.Option(7, "--max-moves", help="Most moves of a path."),
        overwrite: bool = overwrite_option("--out"),
    ) -> None:
        """Shortest paths between random viewpoint pairs (4–7 moves) on the train scans, R2R format."""
        from syfis.builder.augment import check_counts, sample_paths, train_scans, write_r2r
        from syfis.data.datadir import DataDir
        from syfis.errors import SyfisError
        from syfis.io.owners import new_file
        from syfis.runtime.progress import JobProgress

        check_counts(num, min_moves, max_moves)  # before any output
        new_file(out, "--out", "paths.json", overwrite=overwrite)
        if data_dir is None:
            from syfis.sample import default_sample_world

            data = default_sample_world()
            console.print(
                f"[yellow]No --data-dir given: sampling on the built-in sample world at {data.root}.[/]"
            )
        else:
            data = DataDir.open(data_dir)
        if split != "train":
            raise SyfisError(
                "augmentation paths are sampled on the train scans only (docs/design.md §6): "
                "use --split train"
            )
        scans = train_scans(data)
        store = data.graphs()
        missing = [s for s in scans if s not in store]
        if missing:
            raise SyfisError(f"{len(missing)} train scans have no connectivity file, e.g. {missing[0]}")
        # a bar on a terminal, plain lines in a pipe or a log (syfis.runtime.progress)
        with JobProgress("shortest paths", len(scans), unit="scans", console=console) as bar:
            records = sample_paths(store, scans, num, seed, min_moves, max_moves, on_scan=bar.advance)
        count, steps = write_r2r(records, out)
        console.print(f"wrote {count:,} trajectories ({steps:,} steps) on {len(scans)} scans to {out}")
