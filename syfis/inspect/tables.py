"""Rich renderings of the inspect results for the terminal."""

from __future__ import annotations

from typing import Any

from rich.columns import Columns
from rich.console import Group
from rich.table import Table
from rich.text import Text

from syfis.errors import Problem
from syfis.inspect.context import StepContext


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def summary_renderable(summary: dict[str, Any], title: str) -> Group:
    parts = []
    splits = Table(title=title, title_justify="left", show_edge=False)
    for name in ("split", "rows", "trajectories", "rows/traj"):  # rows: the steps the build kept
        splits.add_column(name, justify="left" if name == "split" else "right", overflow="fold")
    for split, entry in (summary.get("splits") or {}).items():
        trajs = entry.get("trajectories", 0)
        splits.add_row(
            split, f"{entry['rows']:,}", f"{trajs:,}", f"{entry['rows'] / trajs:.2f}" if trajs else ""
        )
    if len(summary.get("splits") or {}) > 1:
        splits.add_row(
            "[b]all[/]",
            f"[b]{summary['rows']:,}[/]",
            f"[b]{summary.get('trajectories', 0):,}[/]",
            f"{summary.get('rows_per_trajectory', 0):.2f}",
        )
    parts.append(splits)

    facts = Table(show_header=False, show_edge=False, box=None, padding=(0, 2))
    facts.add_column(style="dim", overflow="fold")
    facts.add_column(overflow="fold")
    if "scans" in summary:
        facts.add_row("scans", f"{summary['scans']:,}")
    if "fallback" in summary:
        fb = summary["fallback"]
        facts.add_row(
            "fallback rate", f"{_pct(fb['rate'])} ({fb['rows']:,} steps without a distinctive landmark)"
        )
    neg = summary.get("negatives")
    if neg:
        kinds = ", ".join(f"{k} {v['per_row']:.2f}" for k, v in neg["by_kind"].items())
        hist = ", ".join(f"{k}: {v:,}" for k, v in neg["per_row_histogram"].items())
        facts.add_row(
            "negatives per row", f"{neg['per_row_mean']:.2f} (by kind: {kinds}; rows with k: {hist})"
        )
    for name, s in (summary.get("landmark_sets") or {}).items():
        facts.add_row(
            f"{name} set size",
            f"mean {s['mean']:.2f}, median {s['median']:.0f}, max {s['max']}, empty {_pct(s['empty_share'])}",
        )
    for key, label in (
        ("distinct_landmarks", "distinct positive landmarks"),
        ("distinct_verbs", "distinct verbs"),
    ):
        if key in summary:
            facts.add_row(label, f"{summary[key]:,}")
    parts.append(facts)

    cells = []
    if summary.get("categories"):
        cats = Table(title="categories", show_edge=False)
        cats.add_column("category", overflow="fold")
        cats.add_column("steps", justify="right", overflow="fold")
        cats.add_column("share", justify="right", overflow="fold")
        for c, k in summary["categories"].items():
            cats.add_row(c, f"{k:,}", _pct(summary["category_share"][c]))
        cells.append(cats)
    for key, title, column in (
        ("top_landmarks", "positive landmarks", "landmark"),
        ("top_verbs", "verbs", "verb"),
        ("top_distinctive", "distinctive sets", "landmark"),
    ):
        if summary.get(key):
            t = Table(title=title, show_edge=False)
            t.add_column(column, overflow="fold")
            t.add_column("steps", justify="right", overflow="fold")
            for value, count in summary[key]:
                t.add_row(str(value), f"{count:,}")
            cells.append(t)
    if cells:
        # Side by side where the terminal is wide enough, wrapped below each other where not.
        parts.append(Columns(cells, padding=(1, 3)))
    drops = summary.get("drop_reasons")
    if drops:
        t = Table(title="dropped during the build (meta/info.json)", title_justify="left", show_edge=False)
        t.add_column("split", overflow="fold")
        t.add_column("reason", overflow="fold")
        t.add_column("steps", justify="right", overflow="fold")
        for split, reasons in drops.items():
            for reason, count in reasons.items():
                t.add_row(split, reason, f"{count:,}")
        parts.append(t)
    return Group(*parts)


def _short(file: str, root: str | None) -> str:
    if root and file.startswith(root.rstrip("/") + "/"):
        return file[len(root.rstrip("/")) + 1 :]
    return file


def problems_renderable(problems: list[Problem], root: str | None = None) -> Text:
    """One line per problem — ``file [where]: what (hint)`` — easy to grep and to paste in a bug report."""
    text = Text()
    text.append(f"{len(problems)} problem(s):\n", style="bold red")
    for p in problems:
        text.append(_short(p.file, root), style="bold")
        if p.record:
            text.append(f" [{p.record}]", style="cyan")
        text.append(f": {p.reason}")
        if p.hint:
            text.append(f" ({p.hint})", style="dim")
        text.append("\n")
    return text


def samples_renderable(rows: list[dict[str, Any]], contexts: list[StepContext | None]) -> Table:
    t = Table(title=f"{len(rows)} sampled step(s)", title_justify="left", show_lines=True)
    t.add_column("step", overflow="fold", max_width=26)
    t.add_column("instruction context", overflow="fold", ratio=3)
    t.add_column("positive / anchor", overflow="fold", ratio=2)
    t.add_column("negatives", overflow="fold", ratio=2)
    t.add_column("sets", overflow="fold", ratio=2)
    for row, ctx in zip(rows, contexts, strict=True):
        where = Text()
        where.append(f"{row['category']}", style="bold")
        where.append(
            f"\n{row['split']} · {row['scan']}\npath {row['path_id']} · step {row['step']}/{row['num_steps']}"
            f"\nview {row['agent_view']} → {row['target_view']}"
        )
        if ctx is None:
            context = Text("—", style="dim")
        else:
            # The first instruction in full; the others only by their FG-R2R chunk at this step
            # (the HTML report shows them all).
            context = Text()
            for j, instr in enumerate(ctx.instructions):
                sub = ctx.sub_instructions[j] if j < len(ctx.sub_instructions) else None
                if j == 0:
                    context.append(f"#{j} ", style="dim")
                    context.append(instr)
                if sub:
                    context.append(f"\n#{j} at this step: ", style="dim")
                    context.append(sub, style="yellow")
            if len(ctx.instructions) > 1:
                context.append(f"\n(+{len(ctx.instructions) - 1} more instructions)", style="dim")
        triplet = Text()
        triplet.append(str(row["positive"]), style="bold green")
        if row.get("fallback"):
            triplet.append(" (fallback)", style="red")
        triplet.append(f"\n{row['anchor']}", style="cyan")
        negs = Text()
        for i, neg in enumerate(row.get("negatives") or []):
            if i:
                negs.append("\n")
            negs.append(f"[{neg['kind']}] ", style="dim")
            negs.append(str(neg["text"]))
        sets = Text()
        for name, style in (("distinctive", "green"), ("hard", "yellow"), ("easy", "dim")):
            items = row.get(name) or []
            sets.append(f"{name}: ", style="bold")
            sets.append(", ".join(map(str, items)) or "—", style=style)
            sets.append("\n" if name != "easy" else "")
        t.add_row(where, context, triplet, negs or Text("none", style="dim"), sets)
    return t


def mentions_renderable(mentions: dict[str, Any]) -> Table:
    word = mentions["word"]
    t = Table(
        title=f"steps whose instruction mentions “{word}”: {mentions['steps']:,} "
        f"({_pct(mentions['steps_share'])}) · positive landmark = “{word}” on "
        f"{mentions.get('landmark_is_word', 0):,}",
        title_justify="left",
        show_edge=False,
    )
    t.add_column("positive landmark", overflow="fold")
    t.add_column("steps", justify="right", overflow="fold")
    t.add_column("share", justify="right", overflow="fold")
    t.add_column("lift", justify="right", overflow="fold")
    for e in mentions["landmarks"]:
        t.add_row(
            str(e["landmark"]),
            f"{e['steps']:,}",
            _pct(e["share"]),
            "" if e["lift"] is None else f"{e['lift']:.2f}",
        )
    return t
