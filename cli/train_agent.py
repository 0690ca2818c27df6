"""`syfis train-agent` — train the VLN-Trans navigation agent (IL + RL + SIG + SS, docs/design.md §8)."""

from __future__ import annotations

from pathlib import Path

import typer

from syfis.cli.common import (
    console,
    device_option,
    err_console,
    open_data_dir,
    preset_option,
    progress_option,
    setup_compute,
    threads_option,
    wandb_option,
)


def register(app: typer.Typer) -> None:
    @app.command("train-agent")
    def train_agent(
        data_dir: Path = typer.Option(
            None, "--data-dir", help="Data dir (default: the built-in sample world with features)."
        ),
        features: Path = typer.Option(
            None, "--features", help="Per-view features (default: DATA/features/)."
        ),
        translator: Path = typer.Option(
            None,
            "--translator",
            help="Pre-trained translator checkpoint; without it the agent is plain Recurrent VLN-BERT.",
        ),
        config_file: Path = typer.Option(None, "--config", help="YAML/JSON file of config overrides."),
        preset: str = preset_option(),
        out: Path = typer.Option(Path("runs/agent"), "--out", help="Run folder (checkpoints, log.jsonl)."),
        iters: int = typer.Option(None, "--iters", help="Train until this iteration."),
        resume: bool = typer.Option(
            False, "--resume", help="Continue the run in --out exactly, from OUT/latest.pt."
        ),
        overwrite: bool = typer.Option(
            False, "--overwrite", help="Replace the earlier agent run in --out (its files only)."
        ),
        blank_instructions: bool = typer.Option(
            False, "--blank-instructions", help="Replace every instruction by an empty one (ablation)."
        ),
        aug: list[Path] = typer.Option([], "--aug", help="Extra R2R-format episode files (augmentation)."),
        dataset: str = typer.Option(
            None, "--dataset",
            help="r2r, r4r or r2r-last: episode files DATA/r2r|r4r|r2r_last/ and that benchmark's defaults "
            "(R4R: 30 actions; R2R-Last: no SS). Default r2r.",
        ),
        episodes: Path = typer.Option(None, "--episodes", help="Training episodes (default: the dataset's)."),
        val_episodes: Path = typer.Option(
            None, "--val-episodes", help="Validation episode file (default: the dataset's --val-split file)."
        ),
        val_split: str = typer.Option("val_unseen", "--val-split", help="Split evaluated periodically."),
        pretrained: Path = typer.Option(
            None, "--pretrained", help="PREVALENT pytorch_model.bin or an agent checkpoint to start from."
        ),
        vocab: Path = typer.Option(None, "--vocab", help="BERT vocab.txt of --pretrained (WordPiece)."),
        strict_pretrained: bool = typer.Option(
            False, "--strict-pretrained", help="Fail when a backbone tensor is not in --pretrained."
        ),
        allow_encoder_mismatch: bool = typer.Option(
            False, "--allow-encoder-mismatch",
            help="Warn instead of refusing when --translator was pre-trained on another language branch "
            "than the one the agent starts from (--pretrained).",
        ),
        freeze_translator: bool = typer.Option(
            False, "--freeze-translator", help="Keep the pre-trained translator fixed (no gradient)."
        ),
        batch_size: int = typer.Option(None, "--batch-size"),
        seed: int = typer.Option(None, "--seed"),
        device: str = device_option(),
        wandb: bool = wandb_option(),
        threads: int = threads_option(),
        progress_every: float = progress_option(),
    ) -> None:
        """Train the navigation agent; evaluates on --val-split and checkpoints to --out.

        Multi-process (DDP): torchrun --nproc_per_node N -m syfis.cli.app train-agent --out RUN ...
        """
        from syfis.agent.config import load_config
        from syfis.agent.train import TrainSetup, train
        from syfis.cli.eval_agent import print_metrics
        from syfis.cli.runs import run_folder
        from syfis.runtime.devices import default_preset, resolve_device

        if wandb:
            from syfis.runtime.tracking import require_wandb

            require_wandb()  # before any work
        setup_compute(threads, progress_every)
        torch_device = resolve_device(device)
        preset = default_preset(preset, torch_device)
        folder = run_folder(out, "train-agent", resume=resume, overwrite=overwrite)  # refused before any work
        data = open_data_dir(data_dir, features=True)
        if not resume:  # a resumed run keeps its checkpoint's config
            console.print(f"preset {preset} on {torch_device}", highlight=False)
        config = load_config(
            preset,
            config_file,
            dataset,
            iters=iters,
            batch_size=batch_size,
            seed=seed,
            use_translator=translator is not None,
            blank_instructions=True if blank_instructions else None,
            freeze_translator=True if freeze_translator else None,
        )
        train_file = episodes or data.episodes_file(config.dataset, "train")
        train_files = [train_file, *aug] if aug or episodes else []
        setup = TrainSetup(
            data.root, out, features, train_files, val_split, translator, pretrained, vocab, resume,
            val_file=val_episodes, strict_pretrained=strict_pretrained, device=device,
            wandb=wandb, allow_encoder_mismatch=allow_encoder_mismatch,
        )
        with folder:
            summary = train(config, setup)
        for line in summary["skipped"]:
            err_console.print(f"[yellow]{line}[/]", highlight=False)
        if summary["final"]:
            print_metrics(
                f"{out.name} on {config.dataset} {val_split} after {summary['iterations']} iterations",
                summary["final"],
            )
        console.print(
            f"run: {out} (latest.pt, best.pt, log.jsonl); {summary['train_episodes']} training "
            f"instructions, {summary['seconds']:.0f} s"
        )
