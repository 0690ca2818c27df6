"""`syfis inspect --html`: one self-contained page — inline CSS, inline SVG charts, base64 JPEG views.

Nothing on the page is fetched: it opens offline and can be mailed as one file. View images are
downscaled (160×120 by default) so a report of a few dozen steps stays around a megabyte or less.
"""

from __future__ import annotations

import base64
import io
from dataclasses import dataclass
from html import escape
from pathlib import Path
from typing import Any

from syfis.inspect import charts
from syfis.inspect.context import StepContext, mention_pattern
from syfis.inspect.viewpoint import ViewpointPanel
from syfis.io.atomicfile import write_text_atomic
from syfis.world.views import view_image_path

THUMB_SIZE = (160, 120)

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:0;background:#f4f5f7;color:#1d2330}
header{background:#1d2f4f;color:#fff;padding:18px 28px}
header h1{margin:0 0 4px;font-size:22px} header p{margin:0;opacity:.85;font-size:13px}
main{padding:18px 28px}
h2{font-size:18px;margin:26px 0 10px;border-bottom:2px solid #d8dce3;padding-bottom:4px}
.grid{display:flex;flex-wrap:wrap;gap:14px}
.panel{background:#fff;border-radius:8px;padding:12px 14px;box-shadow:0 1px 3px rgba(0,0,0,.12)}
.panel svg{max-width:100%;height:auto}
table{border-collapse:collapse;font-size:13px}
td,th{padding:3px 10px;text-align:left;border-bottom:1px solid #eceef2}
th{background:#f0f2f5} td.num{text-align:right;font-variant-numeric:tabular-nums}
.card{background:#fff;border-radius:8px;padding:12px 14px;margin:0 0 16px;
 box-shadow:0 1px 3px rgba(0,0,0,.12)}
.card h3{margin:0 0 6px;font-size:15px} .meta{color:#5b6475;font-size:12px;margin-bottom:6px}
.cat{display:inline-block;padding:1px 8px;border-radius:10px;color:#fff;font-size:12px;font-weight:600}
.instr{font-size:13px;margin:4px 0;color:#2b3242} .instr .sub{background:#fff3bf;padding:0 2px}
mark{background:#ffd43b;padding:0 1px}
.views{display:flex;flex-wrap:wrap;gap:8px;margin:8px 0}
figure{margin:0;border:3px solid transparent;border-radius:6px;padding:2px;background:#f7f8fa}
figure.target{border-color:#e03131;background:#fff0f0} figure.agent{border-color:#1c7ed6}
figure img,figure .noimg{width:160px;height:120px;display:block;border-radius:3px;object-fit:cover}
figure .noimg{background:repeating-linear-gradient(45deg,#e9ecef,#e9ecef 8px,#f8f9fa 8px,#f8f9fa 16px);
 display:flex;align-items:center;justify-content:center;color:#868e96;font-size:11px}
figcaption{font-size:11px;color:#3b4252;margin-top:2px;max-width:160px}
.badge{display:inline-block;background:#e03131;color:#fff;border-radius:3px;padding:0 4px;font-size:10px;
 font-weight:700}
.badge.agent{background:#1c7ed6}
.chips span{display:inline-block;border-radius:10px;padding:1px 8px;margin:2px 3px 2px 0;font-size:12px}
.chips .distinctive{background:#d3f9d8;color:#2b8a3e} .chips .hard{background:#ffe8cc;color:#d9480f}
.chips .easy{background:#e9ecef;color:#495057}
.triplet td:first-child{color:#5b6475;width:90px} .pos{color:#2b8a3e;font-weight:600}
.pano{overflow-x:auto}
.pano table{border-collapse:separate;border-spacing:3px;width:100%;table-layout:fixed;min-width:720px}
.pano col.rowname{width:64px}
.pano td{padding:0;border:3px solid transparent;vertical-align:top;font-size:10px;color:#3b4252;
 overflow-wrap:anywhere}
.pano td img,.pano td .noimg{width:100%;height:auto;aspect-ratio:4/3;display:block}
.noimg.unreadable{background:#fff0f0;color:#c92a2a} .unreadable-list{font-size:13px;max-width:900px}
.pano td.target{border-color:#e03131} .pano td.candidate{border-color:#1c7ed6}
.pano th{background:none;font-size:11px;color:#5b6475;white-space:nowrap}
.neg-hard{color:#d9480f} .neg-easy{color:#495057} .fallback{color:#c92a2a;font-weight:600}
.tier{color:#1864ab;font-weight:600}
"""


PANORAMA_THUMB = (100, 75)


@dataclass(frozen=True)
class ReportInputs:
    """Everything the page shows; built by the CLI, rendered by :func:`render_report`."""

    title: str
    summary: dict[str, Any]
    samples: list[dict[str, Any]]
    contexts: list[StepContext | None]
    views_dirs: list[Path]
    mentions: dict[str, Any] | None = None
    notes: list[str] | None = None
    panel: ViewpointPanel | None = None


def image_data_uri(path: Path, size: tuple[int, int] = THUMB_SIZE) -> str:
    """A downscaled JPEG of the image as a ``data:`` URI; ``OSError`` (PIL's ``UnidentifiedImageError``
    included) when the file cannot be decoded."""
    from PIL import Image

    with Image.open(path) as image:
        thumb = image.convert("RGB")
        thumb.thumbnail(size)
        buffer = io.BytesIO()
        thumb.save(buffer, format="JPEG", quality=82)
    return "data:image/jpeg;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


class ReportImages:
    """The page's view images: each decoded once; one that cannot be (truncated, not an image) becomes
    an "unreadable image" tile and is remembered, so the page is still written and names it once."""

    def __init__(self) -> None:
        self.unreadable: dict[str, str] = {}  # path -> why

    def tile(self, path: Path | None, ix: int, size: tuple[int, int], missing: str) -> str:
        if path is None:
            return f'<div class="noimg">{escape(missing)}</div>'
        if str(path) not in self.unreadable:
            try:
                return f'<img alt="view {ix}" src="{image_data_uri(path, size)}">'
            except (OSError, ValueError, SyntaxError) as e:  # PIL raises these three for bad files
                self.unreadable[str(path)] = f"{type(e).__name__}: {e}"
        return f'<div class="noimg unreadable" title="{escape(str(path))}">unreadable image · view {ix}</div>'

    def summary(self) -> str:
        if not self.unreadable:
            return ""
        items = "".join(f"<li><code>{escape(p)}</code> ({escape(why)})</li>"
                        for p, why in sorted(self.unreadable.items()))
        return (f"<div class='panel unreadable-list'><b>{len(self.unreadable)} view image(s) could not be "
                f"decoded</b> and are shown as “unreadable image”:<ul>{items}</ul></div>")


def find_view(views_dirs: list[Path], scan: str, viewpoint: str, ix: int) -> Path | None:
    """The RGB image of a view in the first folder that has it (``view_image_path`` prefers ``<vp>_rgb/``
    to the semantic-label ``<vp>/`` of a Matterport3D export)."""
    for folder in views_dirs:
        path = view_image_path(folder, scan, viewpoint, ix)
        if path is not None:
            return path
    return None


def _figure(views_dirs: list[Path], scan: str, viewpoint: str, ix: int, caption: str, role: str,
            images: ReportImages) -> str:
    path = find_view(views_dirs, scan, viewpoint, ix) if views_dirs else None
    body = images.tile(path, ix, THUMB_SIZE, f"no image · view {ix}")
    badge = {
        "target": '<span class="badge">TARGET</span> ',
        "agent": '<span class="badge agent">AGENT</span> ',
    }
    return (
        f'<figure class="{role}" data-view="{ix}">{body}<figcaption>{badge.get(role, "")}'
        f"{escape(caption)}</figcaption></figure>"
    )


def _highlight(text: str, word: str | None) -> str:
    if not word:
        return escape(text)
    pattern = mention_pattern(word)
    out, last = [], 0
    for m in pattern.finditer(text):
        out += [escape(text[last : m.start()]), f"<mark>{escape(m.group(0))}</mark>"]
        last = m.end()
    return "".join(out) + escape(text[last:])


def _chips(row: dict[str, Any]) -> str:
    parts = []
    for name in ("distinctive", "hard", "easy"):
        items = row.get(name) or []
        chips = "".join(f'<span class="{name}">{escape(str(x))}</span>' for x in items) or "<em>none</em>"
        parts.append(f"<div class='chips'><b>{name}</b> ({len(items)}): {chips}</div>")
    return "".join(parts)


def _triplet(row: dict[str, Any]) -> str:
    fallback = (
        ' <span class="fallback">fallback (no distinctive landmark)</span>' if row.get("fallback") else ""
    )
    if row.get("tier"):
        fallback = f' <span class="tier">tier: {escape(str(row["tier"]))}</span>' + fallback
    rows = [
        f"<tr><td>positive</td><td class='pos'>{escape(str(row.get('positive')))}</td></tr>",
        f"<tr><td>anchor</td><td>{escape(str(row.get('anchor')))}</td></tr>",
    ]
    for neg in row.get("negatives") or []:
        kind = neg.get("kind")
        rows.append(
            f"<tr><td>negative · {escape(str(kind))}</td><td class='neg-{escape(str(kind))}'>"
            f"{escape(str(neg.get('text')))}</td></tr>"
        )
    if not row.get("negatives"):
        rows.append("<tr><td>negatives</td><td><em>none exist for this step</em></td></tr>")
    return f"<table class='triplet'>{''.join(rows)}</table>{fallback}"


def _card(row: dict[str, Any], context: StepContext | None, views_dirs: list[Path], word: str | None,
          images: ReportImages) -> str:
    category = str(row.get("category"))
    colour = charts.COLOURS.get(category, charts.DEFAULT_COLOUR)
    scan, viewpoint = str(row.get("scan")), str(row.get("viewpoint"))
    head = (
        f"<h3><span class='cat' style='background:{colour}'>{escape(category)}</span> "
        f"{escape(str(row.get('positive')))}</h3>"
        f"<div class='meta'>{escape(str(row.get('split')))} · scan {escape(scan)}"
        f" · path {escape(str(row.get('path_id')))}"
        f" · step {row.get('step')} of {row.get('num_steps')} · viewpoint {escape(viewpoint)}"
        f" · agent view {row.get('agent_view')} · target view {row.get('target_view')}"
        f" · Δheading {_fmt(row.get('rel_heading_deg'))}° · elevation {_fmt(row.get('elevation_deg'))}°</div>"
    )
    instr = ""
    if context is not None:
        lines = []
        for j, text in enumerate(context.instructions):
            sub = context.sub_instructions[j] if j < len(context.sub_instructions) else None
            sub_html = (
                f" <span class='sub'>FG-R2R at this step: {_highlight(sub, word)}</span>" if sub else ""
            )
            lines.append(f"<div class='instr'><b>#{j}</b> {_highlight(text, word)}{sub_html}</div>")
        instr = "".join(lines)
    figures = []
    candidates = row.get("candidates") or []
    candidate_views = row.get("candidate_views") or []
    target, agent = row.get("target_view"), row.get("agent_view")
    next_vp = row.get("next_viewpoint")
    for vp, ix in zip(candidates, candidate_views, strict=False):
        role = "target" if vp == next_vp else ""
        figures.append(_figure(views_dirs, scan, viewpoint, int(ix), f"view {ix} → {str(vp)[:8]}", role,
                                       images))
    if next_vp is None and agent is not None:
        # STOP: T is the agent's own view at the goal (docs/design.md §5).
        figures.insert(
            0,
            _figure(views_dirs, scan, viewpoint, int(agent), f"view {agent} (agent, goal)", "target", images),
        )
    elif agent is not None and agent != target:
        figures.insert(
            0,
            _figure(views_dirs, scan, viewpoint, int(agent), f"view {agent} (agent heading)", "agent",
                    images),
        )
    views = f"<div class='views'>{''.join(figures)}</div>" if figures else ""
    return f"<section class='card'>{head}{instr}{views}{_chips(row)}{_triplet(row)}</section>"


def _fmt(value) -> str:
    # round() to an int first: f"{-0.3:.0f}" is "-0"
    return "–" if value is None else str(round(float(value)))


def _summary_table(summary: dict[str, Any]) -> str:
    rows = [("rows (steps)", f"{summary.get('rows', 0):,}")]
    if "trajectories" in summary:
        rows.append(("trajectories", f"{summary['trajectories']:,}"))
        rows.append(("rows (kept steps) per trajectory", f"{summary['rows_per_trajectory']:.2f}"))
    if "scans" in summary:
        rows.append(("scans", f"{summary['scans']:,}"))
    if "fallback" in summary:
        rows.append(("fallback rate (no distinctive landmark)", f"{100 * summary['fallback']['rate']:.1f} %"))
    for tier, count in (summary.get("tiers") or {}).items():
        rows.append((f"landmark tier {tier}", f"{count:,} ({100 * summary['tier_share'][tier]:.1f} %)"))
    negatives = summary.get("negatives")
    if negatives:
        kinds = ", ".join(f"{k} {v['per_row']:.2f}" for k, v in negatives["by_kind"].items())
        rows.append(("negatives per row", f"{negatives['per_row_mean']:.2f} ({kinds})"))
    for name, stats in (summary.get("landmark_sets") or {}).items():
        rows.append(
            (
                f"{name} set size",
                f"mean {stats['mean']:.2f}, median {stats['median']:.0f}, "
                f"empty {100 * stats['empty_share']:.1f} %",
            )
        )
    for split, entry in (summary.get("splits") or {}).items():
        rows.append(
            (f"split {split}", f"{entry['rows']:,} rows, {entry.get('trajectories', 0):,} trajectories")
        )
    body = "".join(f"<tr><th>{escape(k)}</th><td class='num'>{escape(v)}</td></tr>" for k, v in rows)
    return f"<table>{body}</table>"


def _fmt_lift(lift: float | None) -> str:
    return "" if lift is None else f"{lift:.2f}"


def _mentions_section(mentions: dict[str, Any]) -> str:
    word = escape(mentions["word"])
    if not mentions["steps"]:
        return f"<h2>Instructions that mention “{word}”</h2><p>No step's instruction mentions “{word}”.</p>"
    rows = "".join(
        f"<tr><td>{escape(str(e['landmark']))}</td><td class='num'>{e['steps']:,}</td>"
        f"<td class='num'>{100 * e['share']:.1f} %</td>"
        f"<td class='num'>{_fmt_lift(e['lift'])}</td></tr>"
        for e in mentions["landmarks"]
    )
    chart = charts.barh_chart(
        [(str(e["landmark"]), e["steps"]) for e in mentions["landmarks"]],
        f"Positive landmarks when the instruction mentions “{mentions['word']}”",
    )
    return (
        f"<h2>Instructions that mention “{word}”</h2>"
        f"<p>{mentions['steps']:,} steps ({100 * mentions['steps_share']:.1f} % of all) of "
        f"{mentions['trajectories']:,} trajectories; the positive's landmark is “{word}” itself on "
        f"{mentions['landmark_is_word']:,} of them ({100 * mentions['landmark_is_word_share']:.1f} %); "
        f"{mentions['distinct_landmarks']:,} distinct landmarks.</p>"
        f"<div class='grid'><div class='panel'><table><tr><th>positive landmark</th><th>steps</th>"
        f"<th>share</th><th>lift vs. all steps</th></tr>{rows}</table></div>"
        f"<div class='panel'>{chart}</div></div>"
    )


def _panorama(panel: ViewpointPanel, views_dirs: list[Path], images: ReportImages) -> str:
    """The 36 views as a 3 × 12 panorama: looking up on top, level in the middle, down below."""
    rows = []
    for name, first in (("up +30°", 24), ("level 0°", 12), ("down −30°", 0)):
        cells = []
        for ix in range(first, first + 12):
            path = find_view(views_dirs, panel.scan, panel.viewpoint, ix) if views_dirs else None
            body = images.tile(path, ix, PANORAMA_THUMB, "no image")
            labels = (panel.labels or {}).get(ix, [])
            caption = f"<b>{ix}</b> " + escape(
                ", ".join(labels[:3]) or ("—" if panel.labels is not None else "")
            )
            role = panel.marked.get(ix, "")
            cells.append(f"<td class='{role}' data-view='{ix}'>{body}{caption}</td>")
        rows.append(f"<tr><th>{name}</th>{''.join(cells)}</tr>")
    if panel.steps:
        status = f"{panel.steps} SyFiS step(s) at this viewpoint; red: a target view, blue: a candidate view."
    elif panel.labels is not None and not any(panel.labels.values()):
        status = (
            "No SyFiS step at this viewpoint: the build's detector found no landmark in any of its "
            "views, so every step here was dropped (target_view_has_no_landmarks)."
        )
    else:
        status = "No SyFiS step at this viewpoint in the selected rows."
    headings = "".join(f"<th>{30 * (ix % 12)}°</th>" for ix in range(12))
    return (
        f"<h2>Viewpoint {escape(panel.viewpoint)} · scan {escape(panel.scan)}</h2><p>{escape(status)}</p>"
        f"<div class='panel pano'><table><colgroup><col class='rowname'>{'<col>' * 12}</colgroup>"
        f"<tr><th></th>{headings}</tr>{''.join(rows)}</table></div>"
    )


def render_report(inputs: ReportInputs, images: ReportImages | None = None) -> str:
    """The whole page as one HTML string (``images`` collects the view images that could not be read)."""
    images = images if images is not None else ReportImages()
    s = inputs.summary
    panels = []
    if s.get("categories"):
        panels.append(charts.category_chart(s["categories"]))
    if s.get("tiers"):
        panels.append(charts.barh_chart(list(s["tiers"].items()), "Rows per landmark tier", "rows"))
    if s.get("top_landmarks"):
        panels.append(
            charts.barh_chart([tuple(p) for p in s["top_landmarks"]], "Most frequent positive landmarks")
        )
    if s.get("top_distinctive"):
        panels.append(
            charts.barh_chart(
                [tuple(p) for p in s["top_distinctive"]],
                "Distinctive-landmark frequency",
                "steps where distinctive",
            )
        )
    if s.get("top_verbs"):
        panels.append(charts.barh_chart([tuple(p) for p in s["top_verbs"]], "Most frequent motion verbs"))
    charts_html = "".join(f"<div class='panel'>{p}</div>" for p in panels)
    word = inputs.mentions["word"] if inputs.mentions else None
    cards = "".join(
        _card(row, ctx, inputs.views_dirs, word, images)
        for row, ctx in zip(inputs.samples, inputs.contexts, strict=True)
    )
    notes = "".join(f"<p>{escape(n)}</p>" for n in inputs.notes or [])
    mentions = _mentions_section(inputs.mentions) if inputs.mentions else ""
    panel = _panorama(inputs.panel, inputs.views_dirs, images) if inputs.panel else ""
    samples = (
        f"<h2>Sampled steps ({len(inputs.samples)})</h2>{notes}{cards}"
        if inputs.samples
        else f"<h2>Sampled steps</h2>{notes}<p>No steps sampled.</p>"
    )
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>{escape(inputs.title)}</title><style>{CSS}</style></head><body>"
        f"<header><h1>{escape(inputs.title)}</h1><p>SyFiS dataset report · syfis inspect</p></header><main>"
        f"<h2>Summary</h2><div class='grid'><div class='panel'>{_summary_table(s)}</div>"
        f"{images.summary()}</div>"
        f"<h2>Distributions</h2><div class='grid'>{charts_html}</div>{mentions}{panel}{samples}"
        "</main></body></html>"
    )


def write_report(path: str | Path, inputs: ReportInputs, images: ReportImages | None = None) -> Path:
    """Render and write atomically (temp name, then rename)."""
    return write_text_atomic(render_report(inputs, images), path)
