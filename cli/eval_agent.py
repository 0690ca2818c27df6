"""`syfis eval-agent` — evaluate an agent checkpoint, or score any agent's predictions file.

See docs/design.md §8.
"""

from __future__ import annotations

from pathlib import Path

import typer

from syfis.cli.common import (
    console,
    device_option,
    err_console,
    open_data_dir,
    overwrite_option,
    setup_compute,
    threads_option,
)


def print_metrics(title: str, metrics: dict[str, float]) -> None:
    from rich.table import Table

    table = Table(title=title)
    for name in ("NE", "SR", "SPL", "OSR", "nDTW", "sDTW", "CLS"):
        table.add_column(name, justify="right", overflow="fold")
    table.add_row(
        f"{metrics['NE']:.2f}",
        *(f"{100 * metrics[k]:.1f}" for k in ("SR", "SPL", "OSR", "nDTW", "sDTW", "CLS")),
    )
    console.print(table)
    console.print(
        f"{int(metrics['episodes'])} instructions; NE and path length in metres, the rest in %; "
        f"mean path length {metrics['path_length']:.2f} m"
    )


def register(app: typer.Typer) -> None:
    @app.command("eval-agent")
    def eval_agent(
        checkpoint: Path = typer.Argument(None, help="Agent checkpoint (from `syfis train-agent`)."),
        split: str = typer.Option("val_unseen", "--split", help="Split to evaluate on."),
        dataset: str = typer.Option(
            None, "--dataset", help="r2r, r4r or r2r-last (default: the checkpoint's; r2r for --predictions)."
        ),
        data_dir: Path = typer.Option(
            None, "--data-dir", help="Data dir (default: the built-in sample world with features)."
        ),
        features: Path = typer.Option(
            None, "--features", help="Per-view features (default: DATA/features/)."
        ),
        predictions: Path = typer.Option(
            None, "--predictions", help="Score this submission file instead of running an agent."
        ),
        episodes_file: Path = typer.Option(
            None, "--episodes", help="R2R-format episode file to evaluate on (default: the split's)."
        ),
        out: Path = typer.Option(
            None, "--out", help="Write the agent's predictions (submission format) here."
        ),
        metrics_out: Path = typer.Option(None, "--json", "--metrics-out",
                                         help="Also write the metrics to this JSON file."),
        overwrite: bool = overwrite_option("--out / --json"),
        allow_missing: bool = typer.Option(False, "--allow-missing",
                                           help="Score only the instructions the file predicts."),
        batch_size: int = typer.Option(32, "--batch-size"),
        max_episodes: int = typer.Option(
            0, "--max-episodes", min=0, metavar="N",
            help="Run the agent on the split's first N navigable instructions only (file order), for a "
                 "quick look; 0: all.",
        ),
        device: str = device_option(),
        threads: int = threads_option(),
    ) -> None:
        """NE, SR, SPL, OSR, nDTW, sDTW and CLS of an agent (or of a predictions file) on a split."""
        from syfis.errors import SyfisError
        from syfis.io.owners import new_file

        new_file(out, "--out", "predictions.json", overwrite=overwrite)  # before the evaluation: minutes
        new_file(metrics_out, "--json", "metrics.json", overwrite=overwrite)
        if (checkpoint is None) == (predictions is None):
            raise SyfisError("give an agent CHECKPOINT or --predictions FILE (exactly one)")
        if predictions is not None and max_episodes:
            raise SyfisError("--max-episodes runs an agent CHECKPOINT on fewer instructions; a --predictions "
                             "file is scored as it is (--allow-missing scores only what it predicts)")
        if checkpoint is not None:
            setup_compute(threads)
        data = open_data_dir(data_dir, features=True)
        if predictions is not None:
            from syfis.navigation.metrics import score_predictions_file
            from syfis.world.episodes import read_episodes

            file = episodes_file or data.episodes_file(dataset or "r2r", split)
            episodes = read_episodes(file, require_path=True)
            metrics, _ = score_predictions_file(predictions, episodes, data.graphs(), allow_missing)
            print_metrics(f"{predictions.name} on {file.name}", metrics)
        else:
            from syfis.agent.evaluate import evaluate_checkpoint, write_predictions

            metrics, preds, skips = evaluate_checkpoint(
                checkpoint, data.root, split, features, batch_size,
                dataset=dataset, episodes_file=episodes_file, device=device, max_episodes=max_episodes,
            )
            for line in skips.lines():
                err_console.print(f"[yellow]{line}[/]", highlight=False)
            name = episodes_file.name if episodes_file is not None else f"{dataset or 'its dataset'} {split}"
            print_metrics(f"{checkpoint.name} on {name}", metrics)
            if out is not None:
                console.print(f"predictions: {write_predictions(out, preds)}")
        if metrics_out is not None:
            metrics_out.parent.mkdir(parents=True, exist_ok=True)
            from syfis.io.jsonio import dumps_finite

            metrics_out.write_text(dumps_finite(metrics, indent=1), encoding="utf-8")
