"""`syfis eval-landmarks` — do a build's landmarks match what people name in FG-R2R sub-instructions?

The metrics and the match rule are in syfis/landmarks/agreement.py and docs/landmarks.md.
"""

from __future__ import annotations

from pathlib import Path

import typer

from syfis.cli.common import console, overwrite_option
from syfis.errors import DataError

COLUMNS = ("path_id", "step", "landmark", "target_labels", "distinctive", "fallback")


def register(app: typer.Typer) -> None:
    @app.command("eval-landmarks")
    def eval_landmarks(
        build: Path = typer.Argument(..., help="A `syfis build` output folder."),
        fgr2r: Path = typer.Option(..., "--fgr2r", help="FG-R2R file of the split (FGR2R_val_seen.json)."),
        split: str = typer.Option(None, "--split",
                                  help="Split of the build to score (default: the only one)."),
        seed: int = typer.Option(0, "--seed", help="Seed of the permutation and of the random labels."),
        json_out: Path = typer.Option(None, "--json", help="Write the metrics as JSON."),
        overwrite: bool = overwrite_option("--json"),
    ) -> None:
        """Agreement of a build's landmarks with FG-R2R human sub-instructions, against chance."""
        import json

        from syfis.io.owners import new_file
        from syfis.landmarks.agreement import evaluate, sub_instructions
        from syfis.landmarks.rooms import load_room_map
        from syfis.world.episodes import read_fgr2r

        new_file(json_out, "--json", "landmarks.json", overwrite=overwrite)
        split, steps, rows = read_build_rows(build, split)
        episodes, _problems = read_fgr2r(fgr2r)
        subs = sub_instructions(episodes)
        wanted = {r.path_id for r in rows}
        known = {str(ep.path_id) for ep in episodes}
        if rows and not wanted & known:
            raise DataError(fgr2r, "", f"none of the build's paths (split {split}) is in this FG-R2R file",
                            "give the FG-R2R file of the split that was built")
        room_map = load_room_map()
        room_names = [name for names in room_map.names.values() for name in names]
        report = evaluate(rows, subs, steps, room_names, seed)
        report.update(build=str(build), split=split, fgr2r=fgr2r.name)
        print_report(report)
        if json_out is not None:
            from syfis.io.atomicfile import write_text_atomic

            write_text_atomic(json.dumps(report, indent=1) + "\n", json_out)
            console.print(f"wrote {json_out}")


def read_build_rows(build: Path, split: str | None):
    """(split, its steps, its rows as agreement.Row) of a build folder."""
    import pyarrow.parquet as pq

    from syfis.dataset import load_info, shards_on_disk
    from syfis.landmarks.agreement import Row

    info = load_info(build)
    if split is None:
        if len(info.splits) != 1:
            raise DataError(build, "", f"the build holds splits {', '.join(info.splits) or 'none'}",
                            "pass --split NAME")
        split = next(iter(info.splits))
    entry = info.splits.get(split)
    if entry is None:
        raise DataError(build, "", f"no split {split!r} in this build",
                        f"splits: {', '.join(info.splits) or 'none'}")
    files = [path for path, name in shards_on_disk(build) if name.split == split]
    if not files:
        raise DataError(build, "", f"split {split!r} has no shard files in data/", "rerun the build")
    rows = []
    for file in files:
        table = pq.read_table(file)
        cols = [c for c in (*COLUMNS, "tier") if c in table.column_names]
        for r in table.select(cols).to_pylist():
            rows.append(Row(r["path_id"], int(r["step"]), r["landmark"] or "",
                            tuple(r["target_labels"] or ()), tuple(r["distinctive"] or ()),
                            bool(r["fallback"]), r.get("tier")))
    steps = entry.steps if entry.steps is not None else len(rows)
    return split, steps, rows


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f} %"


def print_report(report: dict) -> None:
    from rich.table import Table

    console.print(f"split {report['split']}: {report['rows']:,} rows of {report['steps']:,} steps "
                  f"(coverage {_pct(report['coverage'])}); {report['sub_instructions']:,} human "
                  f"sub-instructions in {report['fgr2r']}", highlight=False)
    table = Table(title="landmark named by the human sub-instruction")
    for name, justify in (("landmarks", "left"), ("agreed", "right"), ("covered", "right"),
                          ("over covered", "right"), ("over all", "right")):
        table.add_column(name, justify=justify, overflow="fold")
    for name, key in (("the build's", "agreement"), ("permuted across rows", "permuted"),
                      ("random target-view label", "chance_target_label")):
        m = report[key]
        table.add_row(name, str(m["agreed"]), str(m["covered"]), _pct(m["over_covered"]), _pct(m["over_all"]))
    lift = report["lift_over_permuted"]
    table.add_row("lift over permuted", "", "", _pct(lift["over_covered"]), _pct(lift["over_all"]))
    console.print(table)
    kinds = Table(title="precision per kind (row x covering sub-instruction)")
    for name in ("kind", "rows", "pairs", "precision"):
        kinds.add_column(name, justify="left" if name == "kind" else "right")
    for kind, m in report["kinds"].items():
        kinds.add_row(kind, str(m["rows"]), str(m["pairs"]), _pct(m["precision"]))
    console.print(kinds)
    top = report["most_frequent_landmark"]
    console.print(f"distinctive positives {_pct(report['distinctive_share'])} of rows; motion-only rows "
                  f"{report['motion_only_rows']:,}; {report['distinct_landmarks']} distinct landmarks, most "
                  f"frequent {top['landmark']!r} {_pct(top['share'])} of rows", highlight=False)
