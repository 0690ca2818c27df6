"""`syfis vocab nameability` — derive the nameability prior vocab/landmark_nameability.json from R2R train."""

from __future__ import annotations

from pathlib import Path

import typer

from syfis.cli.common import console, open_data_dir, overwrite_option
from syfis.io.resources import vocab_dir

VOCAB_DIR = vocab_dir()


def register(vocab_app: typer.Typer) -> None:
    from syfis.landmarks.salience import NAMEABILITY_FILE, PRIOR_STRENGTH

    @vocab_app.command("nameability")
    def nameability(
        data_dir: Path = typer.Option(None, "--data-dir", help="Data dir with r2r/R2R_train.json, "
                                      "connectivity/ and reverie_bbox/ (default: the sample world)."),
        instructions: Path = typer.Option(None, "--instructions",
                                          help="An R2R-schema file instead of DATA_DIR/r2r/R2R_train.json."),
        canonical: Path = typer.Option(None, "--canonical",
                                       help="Canonical-label table (default vocab/landmark_canonical.tsv)."),
        strength: float = typer.Option(PRIOR_STRENGTH, "--prior-strength", min=0.0,
                                       help="Pseudo-counts shrinking each label's rate to the pooled rate."),
        out: Path = typer.Option(VOCAB_DIR / NAMEABILITY_FILE, "--out", help="File to write."),
        overwrite: bool = overwrite_option("an explicit --out (the default is always regenerated)"),
    ) -> None:
        """How often R2R train instructions name a label that is in a target view of their path."""
        from syfis.io.atomicfile import write_text_atomic
        from syfis.io.owners import new_file
        from syfis.landmarks.salience import derive_nameability, format_nameability

        new_file(out, "--out", NAMEABILITY_FILE, overwrite=overwrite,
                 regenerates=VOCAB_DIR / NAMEABILITY_FILE)
        data = open_data_dir(data_dir)
        file = instructions if instructions is not None else data.r2r_file("train")
        with console.status(f"reading the target views of {file.name}"):
            table, episodes = derive_nameability(file, data.graphs(), data.annotations_dir,
                                                 canonical, strength)
        write_text_atomic(format_nameability(table), out)
        top = sorted(table["labels"].items(), key=lambda kv: (-kv[1]["nameability"], kv[0]))[:5]
        console.print(f"wrote {out}: {len(table['labels'])} labels from {episodes} paths of {file.name} "
                      f"(pooled rate {table['default']:.3f}); most nameable: "
                      + ", ".join(f"{k} {v['nameability']:.2f}" for k, v in top), highlight=False)
