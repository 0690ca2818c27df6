"""What `syfis inspect` does, in order: validate → summarise → mentions → samples → JSON → HTML."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rich.markup import escape

from syfis.errors import SyfisError
from syfis.inspect.context import InstructionIndex, StepContext
from syfis.inspect.dataset import BuiltDataset, DatasetInfo
from syfis.inspect.stats import SUMMARY_COLUMNS, summarize
from syfis.io.atomicfile import write_text_atomic

HTML_DEFAULT_SAMPLES = 12


@dataclass
class InspectRequest:
    out: Path
    split: str | None = None
    json_file: Path | None = None
    validate: bool = False
    samples: int = 0
    where: str | None = None
    viewpoint: str | None = None
    seed: int = 0
    html: Path | None = None
    views: list[Path] = field(default_factory=list)
    mentions: str | None = None
    data_dir: Path | None = None
    top: int = 15
    # (a split's saved build config, the dataset folder) -> the `syfis build` command that rebuilds it;
    # given by the CLI (syfis.builder.rebuild), which inspect, a sibling of the builder, does not import
    rebuild_command: Callable[[dict, Path], str] | None = None


def _recorded_paths(info: DatasetInfo | None, key: str, root: Path) -> dict[str, Path]:
    """Per split, a path the build recorded (``data_dir``, ``trajectories``), if it exists; recorded
    paths are relative to the dataset ``root`` (or ``~/…``), so this works from any directory."""
    out = {}
    for name, split in info.splits.items() if info is not None else ():
        path = split.input_path(key, root)
        if path is not None and path.exists():
            out[name] = path
    return out


def instruction_index(request: InspectRequest, info: DatasetInfo | None) -> InstructionIndex:
    """R2R / FG-R2R text from --data-dir, else from the data dir and trajectory files the build recorded."""
    if request.data_dir is not None and not request.data_dir.is_dir():
        raise SyfisError(
            f"--data-dir {request.data_dir}: folder not found "
            "(pass the folder the build read, e.g. ../shared/data)"
        )
    recorded = _recorded_paths(info, "data_dir", request.out)
    data_dir = request.data_dir or (next(iter(recorded.values())) if recorded else None)
    trajectories = {} if request.data_dir is not None else _recorded_paths(info, "trajectories", request.out)
    return InstructionIndex(data_dir, trajectories)


def views_dirs(request: InspectRequest, index: InstructionIndex) -> list[Path]:
    for folder in request.views:
        if not folder.is_dir():
            raise SyfisError(
                f"--views {folder}: folder not found (it should hold <scan>/<viewpoint>/<ix>.jpg)"
            )
    dirs = list(request.views)
    if index.data is not None:
        dirs += [d for d in index.data.views_dirs() if d not in dirs]
    return dirs


def _rebuild_lines(dataset: BuiltDataset, problems: list, request: InspectRequest) -> list[str]:
    """The exact `syfis build` command of each split the problems touch (every split when they name
    none), from the config meta/info.json saved; nothing when info.json cannot be read."""
    from syfis.dataset import parse_shard_name

    if request.rebuild_command is None:
        return []
    try:
        info = dataset.info_or_none()
    except SyfisError:
        return []
    if info is None:
        return []
    touched = set()
    for p in problems:
        name = parse_shard_name(Path(p.file).name)
        if name is not None:
            touched.add(name.split)
        if p.record.startswith("split "):
            touched.add(p.record.split()[1])
    splits = [s for s in info.splits if s in touched] or list(info.splits)
    return [f"rebuild {s}: {request.rebuild_command(info.splits[s].config, request.out)}" for s in splits
            if info.splits[s].config]


@dataclass
class Inspection:
    """One `syfis inspect` run: the request, the consoles, and what each part made so far; ``result``
    is the JSON the run writes (--json), filled part by part in this order."""

    request: InspectRequest
    console: Any
    err_console: Any
    dataset: BuiltDataset
    result: dict[str, Any]
    info: DatasetInfo | None = None
    table: Any = None  # the pyarrow table of the rows the parts read
    index: InstructionIndex | None = None
    title: str = ""
    summary: dict[str, Any] = field(default_factory=dict)
    mentions: dict[str, Any] | None = None
    rows: list[dict[str, Any]] = field(default_factory=list)
    contexts: list[StepContext | None] = field(default_factory=list)


def validate_part(run: Inspection) -> bool:
    """--validate: check every shard against meta/info.json; print ``valid`` or the problems with the
    command that rebuilds each split they touch. False when there are problems."""
    from syfis.inspect import tables
    from syfis.inspect.validate import validate_dataset

    request, console, err_console = run.request, run.console, run.err_console
    report = validate_dataset(run.dataset)
    run.result["validation"] = {
        "ok": report.ok,
        "shards_checked": report.shards_checked,
        "rows_checked": report.rows_checked,
        "problems": [
            {"file": p.file, "where": p.record, "what": p.reason, "hint": p.hint} for p in report.problems
        ],
    }
    if report.ok:
        console.print(
            f"[green]valid:[/] {report.shards_checked} shards, {report.rows_checked:,} rows match "
            "meta/info.json (checksums, counts, types, values)"
        )
        return True
    # soft_wrap: one problem is one line also in a pipe (rich would fold it at 80 columns)
    err_console.print(tables.problems_renderable(report.problems, str(request.out)), soft_wrap=True)
    for line in _rebuild_lines(run.dataset, report.problems, request):
        err_console.print(line, highlight=False, markup=False)
    err_console.print(f"[bold red]invalid:[/] {len(report.problems)} problem(s) in {request.out}")
    return False


def read_table(run: Inspection) -> None:
    """The rows the requested parts read: every column for samples or a report, else the summary's."""
    request = run.request
    if run.info is not None:  # validate reports this itself; every other part needs a format it reads
        run.info.check_readable(run.dataset.info_path)
    run.table = run.dataset.read(
        columns=None if (request.samples or request.html) else _summary_columns(request), split=request.split
    )


def select_steps(request: InspectRequest, table) -> tuple[int, Any]:
    """How many steps to sample (--samples, or HTML_DEFAULT_SAMPLES for a report) and the rows --where
    selects among; (0, None) when nothing is sampled, where --where / --viewpoint are refused."""
    n_samples = request.samples or (HTML_DEFAULT_SAMPLES if request.html else 0)
    if n_samples:
        from syfis.inspect.where import apply_where

        return n_samples, apply_where(table, request.where)  # a bad --where fails before any output
    if request.where or request.viewpoint:
        option = "--where" if request.where else "--viewpoint"
        raise SyfisError(f"{option} chooses the sampled steps: add --samples N or --html FILE")
    return 0, None


def summary_part(run: Inspection) -> None:
    """The summary table (the split's drop reasons only, when --split names one)."""
    from syfis.inspect import tables

    request = run.request
    drops = run.info.drop_reasons if run.info is not None else None
    if request.split and drops:
        drops = {k: v for k, v in drops.items() if k == request.split}
    run.summary = summarize(run.table, top=request.top, drop_reasons=drops)
    run.result["summary"] = run.summary
    run.title = f"SyFiS · {request.out.name}" + (f" · {request.split}" if request.split else "")
    run.console.print(tables.summary_renderable(run.summary, run.title))


def mentions_part(run: Inspection) -> None:
    """--mentions: the steps whose instruction mentions the word, against all steps."""
    from syfis.inspect import tables
    from syfis.inspect.context import rows_mentioning
    from syfis.inspect.samples import mention_analysis

    request = run.request
    mask = rows_mentioning(run.table, request.mentions, run.index)
    run.mentions = mention_analysis(run.table, mask, request.mentions, top=request.top)
    run.result["mentions"] = run.mentions
    run.console.print(tables.mentions_renderable(run.mentions))


def samples_part(run: Inspection, selected, n_samples: int) -> None:
    """Sample ``n_samples`` of the ``selected`` steps (seeded) with their instruction context; print
    them when --samples asked for them (a report alone only shows them in the HTML)."""
    from syfis.inspect import tables
    from syfis.inspect.samples import sample_rows

    request = run.request
    if request.viewpoint and request.viewpoint not in set(selected.column("viewpoint").to_pylist()):
        run.err_console.print(f"[yellow]note:[/] no selected step is at viewpoint {request.viewpoint}")
    run.rows = sample_rows(selected, n_samples, request.seed, request.viewpoint)
    run.contexts = [run.index.context(r["split"], str(r["path_id"]), int(r["step"]), r.get("instructions"))
                    for r in run.rows]
    run.result["samples"] = {
        "where": request.where,
        "seed": request.seed,
        "matching_rows": selected.num_rows,
        "steps": [{"split": r["split"], "traj_id": r["traj_id"], "step": r["step"]} for r in run.rows],
    }
    if request.samples:
        run.console.print(tables.samples_renderable(run.rows, run.contexts))
        if not run.index.available() and "instructions" not in run.table.column_names:
            run.console.print("[dim]instruction context: pass --data-dir to show the R2R instructions[/]")


def html_part(run: Inspection) -> None:
    """--html: the report (summary, mentions, step cards with their views, a viewpoint's panorama),
    with notes on what it could not show; warns about view images that could not be decoded."""
    from syfis.inspect.html import ReportImages, ReportInputs, write_report

    request = run.request
    dirs = views_dirs(request, run.index)
    notes = []
    if request.where:
        notes.append(f"Steps matching: {request.where} ({run.result['samples']['matching_rows']:,} rows).")
    if not dirs:
        notes.append("No view images: pass --views DIR (or --data-dir with views/) to see each step's views.")
    panel = None
    viewpoint = request.viewpoint or _where_viewpoint(request.where)
    if viewpoint:
        from syfis.inspect.viewpoint import build_panel

        panel = build_panel(run.table, dirs, viewpoint, run.info, request.out)
        if panel is None:
            notes.append(f"Viewpoint {viewpoint}: no step of the dataset and no view folder names it.")
    inputs = ReportInputs(run.title, run.summary, run.rows, run.contexts, dirs, run.mentions, notes, panel)
    images = ReportImages()
    path = write_report(request.html, inputs, images)
    size = os.path.getsize(path)
    run.console.print(f"report written to {path} ({size / 1e6:.2f} MB, {len(run.rows)} step cards)")
    if images.unreadable:
        first = next(iter(sorted(images.unreadable)))
        run.err_console.print(f"[yellow]warning:[/] {len(images.unreadable)} view image(s) could not be "
                              f"decoded (e.g. {escape(first)}), shown as \"unreadable image\" and listed in "
                              "the report's summary; check them with `syfis validate --images`",
                              highlight=False, soft_wrap=True)


def run_inspect(request: InspectRequest, console, err_console) -> bool:
    """Run the requested parts; False when validation found problems."""
    started = time.perf_counter()
    run = Inspection(request, console, err_console, BuiltDataset(request.out),
                     result={"dataset": str(request.out), "split": request.split})
    # --validate lists a malformed info.json among its problems; every other part stops on it
    if request.validate and not validate_part(run):
        _write_json(request.json_file, run.result)
        return False
    run.info = run.dataset.info_or_none()
    read_table(run)
    n_samples, selected = select_steps(request, run.table)
    summary_part(run)
    run.index = instruction_index(request, run.info)
    if request.mentions:
        mentions_part(run)
    if selected is not None:
        samples_part(run, selected, n_samples)
    _write_json(request.json_file, run.result)
    if request.json_file:
        console.print(f"numbers written to {request.json_file}")
    if request.html:
        html_part(run)
    console.print(f"[dim]inspected {run.table.num_rows:,} rows in {time.perf_counter() - started:.1f} s[/]")
    return True


def _where_viewpoint(where: str | None) -> str | None:
    """The viewpoint a ``--where viewpoint=VP`` names (one value), for the report's panorama."""
    if not where:
        return None
    from syfis.inspect.where import parse_where

    named = [
        c.values[0]
        for c in parse_where(where)
        if c.column == "viewpoint" and c.op == "=" and len(c.values) == 1
    ]
    return named[0] if named else None


def _summary_columns(request: InspectRequest) -> list[str]:
    return list(SUMMARY_COLUMNS) + (["path_id", "instructions"] if request.mentions else [])


def _write_json(path: Path | None, result: dict[str, Any]) -> None:
    if path is None:
        return
    write_text_atomic(json.dumps(result, indent=2, ensure_ascii=False), path)
