"""Training curves from ``log.jsonl`` files: losses on the left, validation metrics on the right."""

from __future__ import annotations

import json
from pathlib import Path


def read_log(path: str | Path) -> tuple[list[dict], list[dict]]:
    """(train records, eval records); for a step logged twice (a resumed run) the last record wins."""
    train: dict[int, dict] = {}
    evals: dict[tuple[int, str], dict] = {}
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        if not line.strip():
            continue
        rec = json.loads(line)
        if "step" not in rec:  # the run's data summary
            continue
        if "eval" in rec:
            evals[(rec["step"], rec["eval"])] = rec
        else:
            train[rec["step"]] = rec
    return [train[s] for s in sorted(train)], [evals[k] for k in sorted(evals)]


def plot_curves(logs: dict[str, str | Path], out: str | Path) -> Path:
    """One PNG comparing runs: SIG and DSL training losses; validation DSL ranking and landmark accuracy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for label, path in logs.items():
        train, evals = read_log(path)
        steps = [r["step"] for r in train]
        (line,) = axes[0].plot(steps, [r["sig"] for r in train], label=f"{label} SIG")
        axes[0].plot(steps, [r["dsl"] for r in train], linestyle="--", color=line.get_color(),
                     label=f"{label} DSL")
        for split in sorted({r["eval"] for r in evals}):
            rs = [r for r in evals if r["eval"] == split]
            xs = [r["step"] for r in rs]
            axes[1].plot(xs, [r["dsl_ranking_accuracy"] for r in rs], marker="o", color=line.get_color(),
                         label=f"{label} ({split})")
            axes[2].plot(xs, [r["landmark_accuracy"] for r in rs], marker="o", color=line.get_color(),
                         label=f"{label} ({split})")
            if rs:
                axes[1].axhline(rs[-1]["dsl_chance"], color="grey", linestyle=":", linewidth=1)
                axes[2].axhline(1.0 / max(rs[-1]["landmark_distinct"], 1), color="grey", linestyle=":",
                                linewidth=1)
    axes[0].set(title="training losses", xlabel="step", ylabel="loss")
    axes[1].set(title="DSL ranking accuracy (dotted: chance)", xlabel="step", ylim=(0, 1))
    axes[2].set(title="grounded landmark accuracy (dotted: 1/#landmarks)", xlabel="step", ylim=(0, 1))
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(out)
    return out


def main(argv: list[str] | None = None) -> None:
    """``python -m syfis.translator.plot OUT.png LABEL=log.jsonl ...``"""
    import sys

    args = sys.argv[1:] if argv is None else argv
    if len(args) < 2:
        raise SystemExit("usage: python -m syfis.translator.plot OUT.png LABEL=log.jsonl [...]")
    logs = dict(a.split("=", 1) for a in args[1:])
    print(plot_curves(logs, args[0]))


if __name__ == "__main__":
    main()
