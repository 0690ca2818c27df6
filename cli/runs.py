"""The run folders of the training verbs (``train-translator``, ``train-agent``): one run per folder,
never mixed with another verb's run (docs/cli.md "Output folders and run folders"). Its own module:
the evaluation verbs share cli/common.py and never import training."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path


def run_folder(out: Path, verb: str, *, resume: bool, overwrite: bool) -> contextlib.AbstractContextManager:
    """The run folder check of the training verbs (:func:`syfis.io.owners.claim_run_folder`), made at
    once; the returned context holds the folder for the run. Refused when it holds another run, or a
    finished one without ``--resume`` / ``--overwrite``. Runs of a syfis older than the ownership record
    are known by their checkpoints. Under torchrun only rank 0 checks (the others would see the files
    rank 0 has just begun to write)."""
    from syfis.agent.train import BEST, LATEST
    from syfis.io.owners import claim_run_folder
    from syfis.translator.train import CHECKPOINT_NAME

    if int(os.environ.get("RANK", "0") or 0) != 0:
        return contextlib.nullcontext()
    checkpoints = {"train-translator": (CHECKPOINT_NAME,), "train-agent": (LATEST, BEST)}
    legacy = {v: (lambda folder, _name, names=names: any((folder / n).is_file() for n in names))
              for v, names in checkpoints.items()}
    return claim_run_folder(out, verb, resume=resume, overwrite=overwrite, legacy=legacy)
