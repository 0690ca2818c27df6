"""`syfis build` — SyFiS rows for one split: landmark sets, triplets, sharded Parquet (docs/build.md)."""

from __future__ import annotations

import contextlib
import signal
from pathlib import Path

import typer

from syfis.cli.common import console, err_console, progress_option, setup_compute, threads_option
from syfis.runtime.interrupts import Interrupted


@contextlib.contextmanager
def _progress(description: str, total: int):
    from syfis.runtime.progress import JobProgress

    with JobProgress(description, total, unit="trajectories", console=console) as bar:
        yield bar.advance


def _print_summary(entry: dict, split: str, out: Path) -> None:
    from rich.table import Table

    table = Table(title=f"syfis build {split}", show_header=True)
    table.add_column("stage", overflow="fold")
    table.add_column("in", justify="right", overflow="fold")
    table.add_column("out", justify="right", overflow="fold")
    table.add_column("dropped (reason: count)", overflow="fold")
    table.add_column("s", justify="right", overflow="fold")
    for stage in entry["pipeline"]:
        dropped = ", ".join(f"{k}: {v:,}" for k, v in stage["dropped"].items()) or "-"
        table.add_row(
            stage["name"], f"{stage['inputs']:,}", f"{stage['outputs']:,}", dropped, f"{stage['seconds']:.2f}"
        )
    console.print(table)
    cats = ", ".join(f"{k} {v:,}" for k, v in entry["categories"].items())
    console.print(
        f"rows {entry['rows']:,} of {entry['steps']:,} steps "
        f"({entry['trajectories_with_rows']:,} trajectories) — categories: {cats}"
    )
    console.print(
        f"distinctive positives {entry['distinctive_share_of_steps']:.1%} of steps, fallback rate "
        f"{entry['fallback_rate']:.1%} of rows, {entry['negatives_per_row']:.2f} negatives per row, "
        f"anchors missing {entry['anchor_missing']:,}, phrases not fitting their landmark "
        f"(fallback) {entry['phrase_fallback']:,}"
    )
    _print_tiers(entry)
    state = (
        "complete" if entry["complete"] else f"{len(entry['shards'])} of {entry['num_shards']} shards present"
    )
    console.print(f"wrote {out}/data/{split}-*.parquet ({state}), {out}/meta/info.json, {_card(out)}")


def _card(out: Path) -> str:
    from syfis.builder.output import OutputDir

    card = out / "README.md"
    if OutputDir(out).owns(card.name):
        return str(card)
    return f"no dataset card ({card} is not the build's: kept)"


def _print_tiers(entry: dict) -> None:
    """The rows of each landmark tier (--landmark-rule default): docs/build.md "Landmark tiers"."""
    tiers = entry.get("tiers") or {}
    if tiers:
        reasons = ", ".join(f"{k} {v:,}" for k, v in (entry.get("motion_only_reasons") or {}).items())
        console.print("landmark tiers: " + ", ".join(f"{k} {v:,}" for k, v in tiers.items())
                      + (f" (motion only: {reasons})" if reasons else ""))


def register(app: typer.Typer) -> None:
    @app.command("build")
    def build(
        split: str = typer.Option(None, "--split", help="Split name (R2R: train, val_seen, val_unseen)."),
        data_dir: Path = typer.Option(
            None, "--data-dir", help="Data dir (default: the built-in sample world)."
        ),
        trajectories: Path = typer.Option(
            None, "--trajectories", help="Any R2R-format file instead of the split's R2R file."
        ),
        detector: str = typer.Option(
            None,
            "--detector",
            help="clip | annotations (default: annotations when the data dir has reverie_bbox/, else clip).",
        ),
        annotations: Path = typer.Option(
            None, "--annotations", help="annotations detector: REVERIE BBox dir."
        ),
        mapping: Path = typer.Option(
            None, "--mapping", help="annotations detector: raw name → clean name file."
        ),
        views: Path = typer.Option(
            None, "--views", help="clip detector: <scan>/<viewpoint>/<ix>.jpg folder."
        ),
        image_embeddings: Path = typer.Option(
            None, "--image-embeddings", help="clip detector: precomputed view vectors (HDF5 or R2R TSV)."
        ),
        feature_stage: str = typer.Option(
            None, "--feature-stage", help="clip detector: auto | joint | pre-ln-post | pre-proj."
        ),
        clip_model: str = typer.Option(None, "--clip-model", help="clip detector: open_clip model name."),
        clip_pretrained: str = typer.Option(
            None, "--clip-pretrained", help="clip detector: tag or checkpoint."
        ),
        vocab: Path = typer.Option(None, "--vocab", help="clip detector: label list."),
        prompt: str = typer.Option(None, "--prompt", help="clip detector: prompt with {label}."),
        tau: float = typer.Option(None, "--tau", help="clip detector: softmax temperature."),
        top_k: int = typer.Option(None, "--top-k", help="Labels kept per view."),
        device: str = typer.Option(None, "--device", help="clip detector: cpu | cuda | auto."),
        landmark_table: Path = typer.Option(
            None, "--landmark-table", help="Landmark table (default OUT/landmarks/<detector>.parquet)."
        ),
        out: Path = typer.Option(None, "--out", help="Output folder (default ./syfis-out)."),
        workers: int = typer.Option(None, "--workers", help="Processes writing shards."),
        num_shards: int = typer.Option(
            None, "--num-shards", help="Shards (default: 1 per 50k trajectories)."
        ),
        shard_index: int = typer.Option(None, "--shard-index", help="Build only this shard (0-based)."),
        seed: int = typer.Option(None, "--seed", help="Seed of all draws (default 0)."),
        config: Path = typer.Option(
            None, "--config", help="YAML/JSON file; keys are these flag names (- or _). CLI overrides it."
        ),
        motion_rule: str = typer.Option(None, "--motion-rule", help="paper | reference | goal."),
        landmark_rule: str = typer.Option(None, "--landmark-rule", help="default (tiers) | paper."),
        phrase_temperature: float = typer.Option(
            None, "--phrase-temperature",
            help="default rule: phrases drawn with p ∝ (R2R count)^T; 0 = uniform (default 0.5).",
        ),
        theta_h: float = typer.Option(None, "--theta-h", help="paper rule: heading threshold, degrees."),
        theta_e: float = typer.Option(None, "--theta-e", help="paper rule: elevation threshold, degrees."),
        phrases: Path = typer.Option(
            None, "--phrases", help="Motion dictionary (default vocab/motion_verbs.json)."
        ),
        no_distinctive: str = typer.Option(
            None, "--no-distinctive", help="When T∖O is empty: top1 (fallback=true) or skip."
        ),
        negatives: int = typer.Option(None, "--negatives", help="Negatives per row (default 3)."),
        hard_negatives: int = typer.Option(
            None, "--hard-negatives", help="How many negatives are hard (T∩O) when enough exist (default 1)."
        ),
        template: str = typer.Option(  # the default spelled out: syfis.dataset.DEFAULT_TEMPLATE (tested)
            None, "--template", help='Sub-instruction template, default "{verb} the {landmark}".'
        ),
        overwrite: bool = typer.Option(
            False, "--overwrite", help="Replace shards of this split from another build."
        ),
        allow_empty: bool = typer.Option(
            False, "--allow-empty", help="Accept a build that yields 0 rows (otherwise an error, exit 1)."
        ),
        min_row_share: float = typer.Option(
            None, "--min-row-share", min=0.0, max=1.0,
            help="Warn when rows fall below this share of steps (default 0.5; annotations 0.1).",
        ),
        min_rows: int = typer.Option(0, "--min-rows", min=0, help="Fail (exit 1) with fewer rows than this."),
        strict: bool = typer.Option(False, "--strict", help="Fail (exit 1) where --min-row-share warns."),
        threads: int = threads_option(),
        progress_every: float = progress_option(),
    ) -> None:
        """Build SyFiS for a split: landmark sets, triplets, sharded Parquet, meta/info.json, card."""
        setup_compute(threads, progress_every, torch_verb=False)
        from syfis.builder import read_config_file, resolve_config, run_build

        # Keys are the flag names, as in a --config file; None = not given on the command line.
        flags = {
            "split": split, "data_dir": data_dir, "trajectories": trajectories, "detector": detector,
            "annotations": annotations, "mapping": mapping, "views": views,
            "image_embeddings": image_embeddings, "feature_stage": feature_stage, "clip_model": clip_model,
            "clip_pretrained": clip_pretrained, "landmark_rule": landmark_rule,
            "phrase_temperature": phrase_temperature,
            "vocab": vocab, "prompt": prompt, "tau": tau, "top_k": top_k, "device": device,
            "landmark_table": landmark_table, "out": out, "workers": workers, "num_shards": num_shards,
            "shard_index": shard_index, "seed": seed, "motion_rule": motion_rule, "theta_h": theta_h,
            "theta_e": theta_e, "phrases": phrases, "no_distinctive": no_distinctive, "negatives": negatives,
            "hard_negatives": hard_negatives, "template": template, "overwrite": overwrite or None,
        }
        file_options = read_config_file(config) if config is not None else {}
        resolved = resolve_config(file_options, flags, source=str(config))
        try:
            entry = run_build(resolved, say=console.print, progress_factory=_progress,
                              allow_empty=allow_empty)
        except KeyboardInterrupt:
            # complete shards are renamed into place only when whole, so what is done survives the stop
            raise Interrupted(
                f"interrupted by SIGINT: the complete shards of {resolved.split} in {resolved.out} are kept; "
                "rerun the same command to build the rest", signal.SIGINT) from None
        _print_summary(entry, resolved.split, Path(resolved.out))
        _check_yield(entry, resolved.split, min_row_share, min_rows, strict)


def _check_yield(entry: dict, split: str, min_row_share: float | None, min_rows: int, strict: bool) -> None:
    """One warning line per reason trajectories were left out, and one for a split with few rows or (the
    default rule, which writes every step) mostly motion-only rows (an error with --strict or below
    --min-rows): a build that ends with almost nothing says so."""
    from rich.markup import escape

    from syfis.builder.advice import low_yield, mostly_motion_only, trajectory_warnings
    from syfis.errors import SyfisError

    for line in trajectory_warnings(entry, split):
        err_console.print(f"[yellow]warning:[/] {escape(line)}", highlight=False)
    low = low_yield(entry, split, min_row_share, min_rows)
    if low is None and (motion_only := mostly_motion_only(entry, split)) is not None:
        low = motion_only, False
    if low is None:
        return
    line, missed = low
    if missed or strict:
        raise SyfisError(line + (" (--strict)" if not missed else ""))
    err_console.print(f"[yellow]warning:[/] {escape(line)} (--strict makes this an error)", highlight=False)
