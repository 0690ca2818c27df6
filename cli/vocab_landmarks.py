"""`syfis vocab landmarks` — derive the landmark vocabulary (vocab/landmarks.txt) from R2R train."""

from __future__ import annotations

from pathlib import Path

import typer

from syfis.cli.common import console, overwrite_option
from syfis.errors import DataError
from syfis.io.resources import read_stoplist, vocab_dir

VOCAB_DIR = vocab_dir()
DEFAULT_OUT = VOCAB_DIR / "landmarks.txt"


def register(vocab_app: typer.Typer) -> None:
    @vocab_app.command("landmarks")
    def landmarks(
        data_dir: Path = typer.Option(None, "--data-dir", help="Data dir holding r2r/R2R_train.json."),
        instructions: Path = typer.Option(None, "--instructions",
                                          help="An R2R-schema file instead of DATA_DIR/r2r/R2R_train.json."),
        out: Path = typer.Option(DEFAULT_OUT, "--out", help="Vocabulary file to write."),
        stoplist: Path = typer.Option(VOCAB_DIR / "landmark_stoplist.txt", "--stoplist",
                                      help="Words that are never landmarks (one per line)."),
        head_stoplist: Path = typer.Option(VOCAB_DIR / "landmark_head_stoplist.txt", "--head-stoplist",
                                           help="Words that are no landmark as a phrase's head."),
        min_count: int = typer.Option(5, "--min-count", min=1, help="Minimum occurrences of a landmark."),
        reference: Path = typer.Option(None, "--reference",
                                       help="A label list to report the overlap with (e.g. faster_obj.txt)."),
        spacy_model: str = typer.Option(None, "--spacy-model", help="spaCy pipeline to use "
                                        "(default en_core_web_sm if installed, else the re-upload)."),
        overwrite: bool = overwrite_option("an explicit --out (the default is always regenerated)"),
    ) -> None:
        """Derive the CLIP landmark vocabulary from the nouns and noun phrases of R2R train instructions."""
        from syfis.io.atomicfile import write_text_atomic
        from syfis.io.owners import new_file
        from syfis.landmarks import vocab_build
        from syfis.motion.nlp import load_spacy, model_origin, resolve_spacy_model

        new_file(out, "--out", "landmarks.txt", overwrite=overwrite, regenerates=DEFAULT_OUT)
        if instructions is None:
            if data_dir is None:
                raise DataError("--data-dir", "", "say where the R2R train instructions are",
                                "pass --data-dir DIR (with r2r/R2R_train.json) or --instructions FILE")
            from syfis.data.datadir import DataDir

            instructions = DataDir.open(data_dir).r2r_file("train")
        texts = vocab_build.instructions_of(instructions)
        stop = read_stoplist(stoplist)
        head_stop = read_stoplist(head_stoplist)
        spacy_model = resolve_spacy_model(spacy_model)
        nlp = load_spacy(spacy_model, disable=("ner",))
        with console.status(f"parsing {len(texts)} instructions with spaCy"):
            forms = vocab_build.count_terms(texts, nlp, stop, head_stop)
        entries = vocab_build.select_entries(forms, min_count)
        if not entries:
            raise DataError(instructions, "", f"no landmark occurs {min_count} times",
                            "lower --min-count or give more instructions")
        header = [f"syfis landmark vocabulary ({len(entries)} landmarks): nouns and noun compounds of "
                  f"{instructions.name} with at least {min_count} occurrences.",
                  "Made by `syfis vocab landmarks`; one landmark per line, synonyms after commas.",
                  f"spaCy model: {spacy_model} {nlp.meta.get('version', '')} ({model_origin(spacy_model)})."]
        write_text_atomic(vocab_build.format_vocabulary(entries, header), out)
        console.print(f"wrote {out}: {len(entries)} landmarks from {len(texts)} instructions "
                      f"(min count {min_count})", highlight=False)
        if reference is not None:
            try:
                ref_lines = reference.read_text(encoding="utf-8").splitlines()
            except OSError as e:
                raise DataError(reference, "", f"cannot read the reference list: {e}") from None
            ov = vocab_build.overlap(entries, ref_lines)
            console.print(f"overlap with {reference.name}: {ov['shared']} of our {ov['landmarks']} landmarks "
                          f"are among its {ov['reference']} labels", highlight=False)
