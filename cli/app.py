"""The ``syfis`` command: a typer app whose verbs each live in their own module.

Heavy libraries (torch, open_clip, spaCy) are imported inside the verbs, so ``syfis --help`` is fast.
"""

from __future__ import annotations

import typer

from syfis.cli import (
    build,
    derive,
    download,
    eval_agent,
    eval_landmarks,
    eval_motion,
    eval_translator,
    export,
    features,
    info,
    inspect,
    landmarks,
    paths,
    train_agent,
    train_translator,
    validate,
    vocab_landmarks,
    vocab_motion,
    vocab_nameability,
    vocab_rooms,
    vocab_spatial,
)
from syfis.cli.common import SyfisGroup

app = typer.Typer(
    name="syfis",
    cls=SyfisGroup,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    help="SyFiS: synthetic fine-grained sub-instructions for VLN (VLN-Trans, ACL 2023) on R2R and "
    "any Matterport3D-style navigation graph.",
)
vocab_app = typer.Typer(cls=SyfisGroup, no_args_is_help=True,
                        help="Derive the vocabularies syfis ships in vocab/ (motion verbs, landmarks, "
                        "spatial words per landmark, nameability, room model).")

for module in (info, validate, download, eval_motion, eval_landmarks, landmarks, build, paths, inspect,
               train_translator, eval_translator, train_agent, eval_agent, derive, export, features):
    module.register(app)
for module in (vocab_motion, vocab_landmarks, vocab_spatial, vocab_nameability, vocab_rooms):
    module.register(vocab_app)
app.add_typer(vocab_app, name="vocab")


def main() -> None:
    app()


if __name__ == "__main__":
    main()
