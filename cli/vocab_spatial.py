"""`syfis vocab spatial` — which spatial words fit each landmark noun, learned from R2R train."""

from __future__ import annotations

from pathlib import Path

import typer

from syfis.cli.common import console, overwrite_option, parse_progress, r2r_split_file
from syfis.io.resources import vocab_dir

VOCAB_DIR = vocab_dir()


def register(vocab_app: typer.Typer) -> None:
    from syfis.motion.spatial import SPATIAL_CURATION_FILE, SPATIAL_FILE
    from syfis.motion.spatial_vocab import DEFAULT_LEARN_MIN, DEFAULT_MIN_COUNT, DEFAULT_MIN_SHARE

    @vocab_app.command("spatial")
    def spatial(
        data_dir: Path = typer.Option(None, "--data-dir", help="Data dir holding r2r/R2R_<split>.json "
                                      "(default: the built-in sample world)."),
        split: str = typer.Option("train", "--split", help="Which R2R split's instructions to read."),
        instructions: Path = typer.Option(None, "--instructions",
                                          help="Any R2R-schema file instead of --data-dir/--split."),
        out: Path = typer.Option(VOCAB_DIR / SPATIAL_FILE, "--out", help="Vocabulary file to write."),
        curation: Path = typer.Option(VOCAB_DIR / SPATIAL_CURATION_FILE, "--curation",
                                      help="Kinds of landmark, their relations, and dropped pairs."),
        min_count: int = typer.Option(DEFAULT_MIN_COUNT, "--min-count", min=1,
                                      help="Keep a relation said at least this often with the noun."),
        min_share: float = typer.Option(DEFAULT_MIN_SHARE, "--min-share", min=0.0, max=0.99,
                                        help="... and making at least this share of the noun's mentions."),
        learn_min: int = typer.Option(DEFAULT_LEARN_MIN, "--learn-min", min=1,
                                      help="Nouns named less often also fit their kind's relations."),
        spacy_model: str = typer.Option(None, "--spacy-model", help="spaCy pipeline to use "
                                        "(default en_core_web_sm if installed, else the re-upload)."),
        batch_size: int = typer.Option(256, "--batch-size", help="Texts per nlp.pipe batch."),
        overwrite: bool = overwrite_option("an explicit --out (the default is always regenerated)"),
    ) -> None:
        """Learn the spatial words ("into", "through", "past", "next to") people use before each landmark."""
        from syfis.io.owners import new_file
        from syfis.motion.spatial_vocab import build_spatial_vocab, write_spatial_vocab

        new_file(out, "--out", SPATIAL_FILE, overwrite=overwrite, regenerates=VOCAB_DIR / SPATIAL_FILE)
        source = instructions if instructions is not None else r2r_split_file(data_dir, split)
        with parse_progress(source) as callbacks:
            doc = build_spatial_vocab(source, spacy_model, curation, min_count=min_count, min_share=min_share,
                                      learn_min=learn_min, batch_size=batch_size, **callbacks)
        write_spatial_vocab(doc, out)
        nouns = doc["nouns"]
        learned = sum(1 for e in nouns.values() if e["learned"])
        dropped = sum(len(v) for v in doc["dropped"].values())
        console.print(f"wrote {out}: {len(nouns)} nouns ({learned} learned from R2R, the rest by kind), "
                      f"{dropped} pairs dropped by {curation.name}", highlight=False)
