"""`syfis train-translator` — pre-train the translator (SIG + DSL) on SyFiS shards (docs/design.md §7)."""

from __future__ import annotations

from pathlib import Path

import typer

from syfis.cli.common import (
    console,
    device_option,
    preset_option,
    progress_option,
    setup_compute,
    threads_option,
    wandb_option,
)


def resolve_features(data: Path, features: Path | None, split: str = "train") -> Path:
    """``--features``, or the single feature file of the data dir the split was built from."""
    if features is not None:
        return features
    from syfis.dataset import load_info
    from syfis.errors import DataError

    info = load_info(data, missing_ok=True)
    candidates: list[Path] = []
    built = info.splits.get(split.split(",")[0].strip()) if info is not None else None
    root = built.input_path("data_dir", data) if built is not None else None
    if root is not None and (root / "features").is_dir():
        candidates = sorted(p for p in (root / "features").iterdir()
                            if p.suffix.lower() in (".h5", ".hdf5", ".tsv"))
    if len(candidates) == 1:
        return candidates[0]
    found = f"found {len(candidates)} feature files" if candidates else "found no feature file"
    raise DataError(data, split, f"no --features given and {found} in the data dir this split was built from",
                    "pass --features FILE (HDF5 \"{scan}_{viewpoint}\" -> (36, D), or the R2R TSV)")


def register(app: typer.Typer) -> None:
    @app.command("train-translator")
    def train_translator(
        data: Path = typer.Option(..., "--data", help="SyFiS dataset folder (OUT of `syfis build`)."),
        features: Path = typer.Option(None, "--features", help="Per-view features: HDF5 or R2R TSV."),
        split: str = typer.Option("train", "--split", help="Split to train on."),
        val_split: list[str] = typer.Option([], "--val-split", help="Split(s) evaluated periodically."),
        config_file: Path = typer.Option(None, "--config", help="YAML/JSON file of config overrides."),
        preset: str = preset_option(),
        out: Path = typer.Option(Path("runs/translator"), "--out",
                                 help="Run folder (checkpoint, log, curve)."),
        steps: int = typer.Option(None, "--steps", help="Train until this global step."),
        resume: bool = typer.Option(False, "--resume",
                                    help="Continue the run in --out exactly, from OUT/checkpoint.pt."),
        overwrite: bool = typer.Option(False, "--overwrite",
                                       help="Replace the earlier translator run in --out (its files only)."),
        blind_vision: bool = typer.Option(False, "--blind-vision",
                                          help="Zero the visual features: the language-only baseline."),
        workers: int = typer.Option(None, "--workers", help="DataLoader worker processes."),
        device: str = device_option(),
        wandb: bool = wandb_option(),
        no_curve: bool = typer.Option(False, "--no-curve", help="Do not draw curve.png at the end."),
        threads: int = threads_option(),
        progress_every: float = progress_option(),
        text_encoder: Path = typer.Option(
            None, "--text-encoder",
            help="Agent checkpoint (or PREVALENT pytorch_model.bin with --vocab) whose frozen language "
                 "branch encodes the texts: needed for a translator the agent can use."),
        vocab: Path = typer.Option(None, "--vocab", help="BERT vocab.txt of a pytorch_model.bin encoder."),
    ) -> None:
        """Pre-train the translator (SIG + DSL) on SyFiS shards.

        Multi-process: torchrun --nproc_per_node N -m syfis.cli.app train-translator --data OUT --features F
        --out RUN (the same options).
        """
        from syfis.cli.runs import run_folder
        from syfis.runtime.devices import default_preset, resolve_device
        from syfis.runtime.distributed import cleanup
        from syfis.translator.config import load_config
        from syfis.translator.train import CHECKPOINT_NAME, train

        if wandb:
            from syfis.runtime.tracking import require_wandb

            require_wandb()  # before any work
        setup_compute(threads, progress_every)
        torch_device = resolve_device(device)
        preset = default_preset(preset, torch_device)
        with run_folder(out, "train-translator", resume=resume, overwrite=overwrite):
            resume_from = None
            if resume:
                from syfis.errors import SyfisError

                resume_from = out / CHECKPOINT_NAME
                if not resume_from.is_file():
                    raise SyfisError(f"--resume: no {CHECKPOINT_NAME} in {out}; start a run without --resume")
            feature_path = resolve_features(data, features, split)
            if resume_from is None:  # a resumed run keeps its checkpoint's config
                console.print(f"preset {preset} on {torch_device}", highlight=False)
            config = load_config(preset, config_file, blind_vision=True if blind_vision else None,
                                 num_workers=workers)
            try:
                ckpt = train(data, feature_path, out, config=config, split=split,
                             val_splits=tuple(val_split), resume=resume_from, steps=steps, console=console,
                             device=device, curve=not no_curve, text_encoder=text_encoder, vocab_txt=vocab,
                             wandb=wandb)
            finally:
                cleanup()  # under torchrun: leave the process group, whatever happened
        curve = "" if no_curve else f"\ncurve: {out / 'curve.png'}"
        console.print(f"checkpoint: {ckpt}\nlog: {out / 'log.jsonl'}{curve}")
