"""`syfis eval-translator` — SIG, DSL and grounded-landmark metrics of a translator checkpoint."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from syfis.cli.common import console, overwrite_option, setup_compute, threads_option


def register(app: typer.Typer) -> None:
    @app.command("eval-translator")
    def eval_translator(
        checkpoint: Path = typer.Argument(..., help="Translator checkpoint (checkpoint.pt)."),
        data: Path = typer.Option(..., "--data", help="SyFiS dataset folder."),
        split: str = typer.Option("val_unseen", "--split", help="Split to evaluate."),
        features: Path = typer.Option(None, "--features", help="Per-view features (default: training ones)."),
        max_examples: int = typer.Option(0, "--max-examples", help="Evenly thinned subset; 0 = all steps."),
        batch_size: int = typer.Option(64, "--batch-size"),
        json_out: Path = typer.Option(None, "--json", help="Also write the metrics to this JSON file."),
        overwrite: bool = overwrite_option("--json"),
        threads: int = threads_option(),
        instructions: Path = typer.Option(
            None, "--instructions",
            help="R2R file whose words are checked against the translator's vocabulary "
                 "(default: val_unseen of the data dir the dataset was built from)."),
    ) -> None:
        """Evaluate a translator checkpoint on a SyFiS split."""
        from syfis.io.owners import new_file

        new_file(json_out, "--json", "metrics.json", overwrite=overwrite)  # before the evaluation: minutes
        setup_compute(threads)
        from rich.table import Table

        from syfis.translator.evaluate_split import evaluate_checkpoint

        metrics, report = evaluate_checkpoint(checkpoint, data, split, features, max_examples=max_examples,
                                              batch_size=batch_size, instructions=instructions)
        for line in report.lines():
            console.print(f"[yellow]{line}[/]", highlight=False)
        table = Table(title=f"{checkpoint} on {split}")
        table.add_column("metric", overflow="fold")
        table.add_column("value", justify="right", overflow="fold")
        for key, value in metrics.items():
            table.add_row(key, f"{value:.4f}" if isinstance(value, float) else str(value))
        console.print(table)
        if "unknown_rate" in metrics:
            console.print(f"unknown to the translator: {100 * metrics['unknown_rate']:.2f} % of the "
                          f"{metrics['instruction_words']} words of {metrics['instructions']}",
                          highlight=False)
        if json_out is not None:
            json_out.parent.mkdir(parents=True, exist_ok=True)
            json_out.write_text(json.dumps(metrics, indent=2) + "\n")
