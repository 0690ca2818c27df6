"""`syfis vocab rooms` — fit the room model (vocab/room_model.json) on R2R train text."""

from __future__ import annotations

from pathlib import Path

import typer

from syfis.cli.common import console, open_data_dir, overwrite_option
from syfis.io.resources import vocab_dir

VOCAB_DIR = vocab_dir()


def register(vocab_app: typer.Typer) -> None:
    from syfis.landmarks.rooms import MODEL_FILE

    @vocab_app.command("rooms")
    def rooms(
        data_dir: Path = typer.Option(None, "--data-dir", help="Data dir with r2r/R2R_train.json and "
                                      "reverie_bbox/ (default: the built-in sample world)."),
        instructions: Path = typer.Option(None, "--instructions",
                                          help="An R2R-schema file instead of DATA_DIR/r2r/R2R_train.json."),
        canonical: Path = typer.Option(None, "--canonical",
                                       help="Canonical-label table (default vocab/landmark_canonical.tsv)."),
        room_types: Path = typer.Option(None, "--room-types",
                                        help="Room types and their words (default vocab/room_types.json)."),
        out: Path = typer.Option(VOCAB_DIR / MODEL_FILE, "--out", help="File to write."),
        overwrite: bool = overwrite_option("an explicit --out (the default is always regenerated)"),
    ) -> None:
        """Fit the naive Bayes room types on the last sentences of R2R train instructions."""
        from syfis.io.atomicfile import write_text_atomic
        from syfis.io.owners import new_file
        from syfis.landmarks.rooms_fit import derive_room_model, format_room_model

        new_file(out, "--out", MODEL_FILE, overwrite=overwrite, regenerates=VOCAB_DIR / MODEL_FILE)
        data = open_data_dir(data_dir)
        file = instructions if instructions is not None else data.r2r_file("train")
        with console.status(f"reading the last viewpoints of {file.name}"):
            model = derive_room_model(file, data.annotations_dir, canonical, room_types)
        write_text_atomic(format_room_model(model), out)
        counts = ", ".join(f"{room} {n}" for room, n in sorted(model["rooms"].items(), key=lambda kv: -kv[1]))
        console.print(f"wrote {out}: {sum(model['rooms'].values())} examples from "
                      f"{model['source']['instructions']} instructions of {file.name} ({counts}); "
                      f"{len(model['labels'])} labels", highlight=False)
