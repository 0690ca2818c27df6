"""Charts for the HTML report, as inline SVG text (matplotlib, Agg; no files, no network)."""

from __future__ import annotations

import io

COLOURS = {
    "FORWARD": "#4e79a7",
    "LEFT": "#f28e2b",
    "RIGHT": "#e15759",
    "UP": "#76b7b2",
    "DOWN": "#59a14f",
    "STOP": "#9c755f",
}
DEFAULT_COLOUR = "#4e79a7"


def _svg(fig) -> str:
    import matplotlib.pyplot as plt

    buffer = io.StringIO()
    fig.savefig(buffer, format="svg", bbox_inches="tight")
    plt.close(fig)
    text = buffer.getvalue()
    # Drop the XML prologue and DOCTYPE so the SVG can sit inline in HTML.
    return text[text.index("<svg") :]


def _figure(width: float, height: float):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    plt.rcParams["svg.fonttype"] = "none"  # real text, not glyph paths: smaller and selectable
    fig, ax = plt.subplots(figsize=(width, height))
    ax.spines[["top", "right"]].set_visible(False)
    return fig, ax


def bar_chart(counts: dict[str, int], title: str, colours: dict[str, str] | None = None) -> str:
    """Vertical bars with the count above each bar."""
    labels, values = list(counts), list(counts.values())
    fig, ax = _figure(5.2, 3.0)
    bars = ax.bar(labels, values, color=[(colours or {}).get(k, DEFAULT_COLOUR) for k in labels])
    ax.bar_label(bars, labels=[f"{v:,}" for v in values], fontsize=8)
    ax.set_title(title, fontsize=11)
    ax.set_ylabel("steps")
    ax.tick_params(axis="x", labelsize=8)
    ax.margins(y=0.15)
    return _svg(fig)


def barh_chart(pairs: list[tuple[str, float]], title: str, xlabel: str = "steps") -> str:
    """Horizontal bars, most frequent on top."""
    pairs = list(pairs)[::-1]
    height = max(1.6, 0.26 * len(pairs) + 0.8)
    fig, ax = _figure(5.2, height)
    if pairs:
        labels, values = zip(*pairs, strict=True)
        bars = ax.barh(list(labels), list(values), color=DEFAULT_COLOUR)
        ax.bar_label(
            bars,
            labels=[f"{v:,}" if isinstance(v, int) else f"{v:.2f}" for v in values],
            fontsize=7,
            padding=2,
        )
        ax.tick_params(axis="y", labelsize=8)
        ax.margins(x=0.15)
    else:
        ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
    ax.set_title(title, fontsize=11)
    ax.set_xlabel(xlabel)
    return _svg(fig)


def category_chart(categories: dict[str, int]) -> str:
    return bar_chart(categories, "Motion category of each step", COLOURS)
