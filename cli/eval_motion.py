"""`syfis eval-motion` — agreement of move categories with FG-R2R human sub-instructions.

See docs/design.md §3.
"""

from __future__ import annotations

from pathlib import Path

import typer

from syfis.cli.common import console, err_console, open_data_dir, overwrite_option


def register(app: typer.Typer) -> None:
    @app.command("eval-motion")
    def eval_motion(
        data_dir: Path = typer.Option(None, "--data-dir", help="Data dir with connectivity/ (and fgr2r/); "
                                      "default: the built-in sample world."),
        fgr2r: Path = typer.Option(None, "--fgr2r",
                                   help="FG-R2R file (default: DIR/fgr2r/FGR2R_<split>.json)."),
        split: str = typer.Option("val_seen", "--split", help="FG-R2R split used when --fgr2r is not given."),
        rule: str = typer.Option("paper", "--rule",
                                 help="Move-category rule: paper, reference, goal or spoken."),
        labels: str = typer.Option("first-clause", "--labels", help="How a sub-instruction is labelled: "
                                   "first-clause (skips 'the door on your left') or first-word."),
        theta_h: float = typer.Option(None, "--theta-h",
                                      help="Heading threshold θh in degrees (default 30, the paper's)."),
        theta_e: float = typer.Option(None, "--theta-e", help="Elevation threshold θe in degrees "
                                      "(default 7.5, chosen on FG-R2R val_seen, see docs/motion.md)."),
        json_out: Path = typer.Option(None, "--json", help="Write the metrics and confusions as JSON."),
        png_out: Path = typer.Option(None, "--png", help="Write confusion heatmaps as PNG."),
        overwrite: bool = overwrite_option("--json / --png"),
    ) -> None:
        """Compare each rule category with the direction words of human sub-instructions."""
        import json

        from rich.progress import Progress

        from syfis.errors import DataError
        from syfis.io.owners import new_file
        from syfis.motion import MotionRule
        from syfis.motion.agreement import evaluate_fgr2r_file

        new_file(json_out, "--json", "agreement.json", overwrite=overwrite)
        new_file(png_out, "--png", "agreement.png", overwrite=overwrite)
        data = open_data_dir(data_dir)
        path = fgr2r if fgr2r is not None else data.fgr2r_file(split)
        if not path.is_file():
            raise DataError(path, "", "FG-R2R file not found",
                            "pass --fgr2r FILE or a --data-dir with fgr2r/")
        defaults = MotionRule()
        motion_rule = MotionRule(rule, defaults.theta_h_deg if theta_h is None else theta_h,
                                 defaults.theta_e_deg if theta_e is None else theta_e)
        with Progress(console=console, transient=True) as progress:
            task = progress.add_task(f"scoring {path.name}", total=None)
            result = evaluate_fgr2r_file(path, data.graphs(), motion_rule,
                                         on_start=lambda n: progress.update(task, total=n),
                                         progress=lambda: progress.advance(task), labeller=labels)
        report = result.to_dict()
        report["file"] = path.name
        _print_report(report, motion_rule)
        for problem in result.skipped[:10]:
            err_console.print(f"skipped: {problem}", markup=False, highlight=False, soft_wrap=True)
        if len(result.skipped) > 10:
            err_console.print(f"... and {len(result.skipped) - 10} more skipped", highlight=False)
        if json_out is not None:
            from syfis.io.atomicfile import write_text_atomic

            write_text_atomic(json.dumps(report, indent=1) + "\n", json_out)
            console.print(f"wrote {json_out}")
        if png_out is not None:
            from syfis.motion.plot import save_confusion_png

            save_confusion_png(report, png_out)
            console.print(f"wrote {png_out}")


def _fmt(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def _print_report(report: dict, rule) -> None:
    from rich.table import Table

    from syfis.motion import CATEGORIES

    console.print(f"rule {rule.describe()}, labels {report['labeller']}, on {report['file']}: "
                  f"{report['scored']} of "
                  f"{report['sub_instructions']} sub-instructions name a direction; "
                  f"{report['skipped_instructions']} instructions skipped")
    summary = Table(title="agreement with human sub-instructions")
    summary.add_column("measure", overflow="fold")
    for key in ("first move", "any move"):
        summary.add_column(key, justify="right", overflow="fold")
    first, anym = report["first_move"], report["any_move"]
    summary.add_row("accuracy", f"{first['accuracy']:.3f}", f"{anym['accuracy']:.3f}")
    summary.add_row("macro recall", f"{first['macro_recall']:.3f}", f"{anym['macro_recall']:.3f}")
    for c in CATEGORIES:
        summary.add_row(f"recall {c} (n={first['support'][c]})", _fmt(first["recall"][c]),
                        _fmt(anym["recall"][c]))
    console.print(summary)
    conf = Table(title="first-move confusion (rows: human, columns: rule)")
    conf.add_column("human \\ rule", overflow="fold")
    for c in CATEGORIES:
        conf.add_column(c, justify="right", overflow="fold")
    for c, row in zip(CATEGORIES, first["confusion"], strict=True):
        conf.add_row(c, *(str(v) for v in row))
    console.print(conf)
