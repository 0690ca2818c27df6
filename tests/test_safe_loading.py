"""A weights file never runs code (issue 20 item 0): every verb that reads a checkpoint or third-party
weights is given a crafted file whose pickle would create a marker file; the marker must not appear and
the verb must fail with one line naming the file. Checkpoints syfis writes load with ``weights_only``,
and ``.safetensors`` weights are accepted."""

from __future__ import annotations

import os
import pickle
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from conftest import REPO
from test_env import tiny_world

from syfis.errors import DataError
from syfis.runtime.checkpointing import read_weights

ENV = {**os.environ, "COLUMNS": "200", "PYTHONPATH": str(REPO), "HF_HUB_OFFLINE": "1"}


class Payload:
    """Unpickling this calls ``open(marker, "w")``: the marker file appears iff the pickle ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def craft(path: Path, marker: Path, legacy: bool = False) -> Path:
    """A file that looks like a syfis agent checkpoint and like a state dict, with the payload inside."""
    obj = {"format": "syfis-agent", "model": {"w": torch.zeros(2)}, "state_dict": {"w": torch.zeros(2)},
           "payload": Payload(marker)}
    path.parent.mkdir(parents=True, exist_ok=True)
    if legacy:  # PREVALENT's pytorch_model.bin is a torch file of the pre-zip (plain pickle) kind
        torch.save(obj, path, _use_new_zipfile_serialization=False)
    else:
        torch.save(obj, path)
    return path


def _syfis(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "syfis.cli.app", *map(str, args)], capture_output=True,
                          text=True, env=ENV, cwd=REPO, timeout=600)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return tiny_world(tmp_path_factory.mktemp("safe") / "data")


def _refused(res: subprocess.CompletedProcess, evil: Path, marker: Path) -> None:
    assert not marker.exists(), "the pickle in the weights file ran"
    assert res.returncode == 1 and "Traceback" not in res.stderr, res.stderr
    errors = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(errors) == 1, res.stderr
    # the refused object is named: open() pickles as io.open
    assert re.match(re.escape(f"error: {evil}: the file holds a Python object (") + r"\w+\.open\) besides "
                    "tensors and plain values; syfis loads weights without running code", errors[0]), errors


VERBS = {
    "eval-agent CKPT": lambda evil, data, out: ["eval-agent", evil, "--data-dir", data],
    "eval-translator CKPT": lambda evil, data, out: ["eval-translator", evil, "--data", data],
    "train-agent --pretrained": lambda evil, data, out: ["train-agent", "--data-dir", data, "--pretrained",
                                                         evil, "--out", out, "--iters", 1],
    "train-agent --translator": lambda evil, data, out: ["train-agent", "--data-dir", data, "--translator",
                                                         evil, "--out", out, "--iters", 1],
    "train-agent --resume": lambda evil, data, out: ["train-agent", "--data-dir", data, "--resume",
                                                     "--out", out, "--iters", 1],
    "train-translator --text-encoder": lambda evil, data, out: [
        "train-translator", "--data", data, "--features", data / "features" / "tiny.h5", "--text-encoder",
        evil, "--out", out, "--steps", 1],
    "train-translator --resume": lambda evil, data, out: [
        "train-translator", "--data", data, "--features", data / "features" / "tiny.h5", "--resume",
        "--out", out, "--steps", 1],
}
RESUME_NAME = {"train-agent --resume": "latest.pt", "train-translator --resume": "checkpoint.pt"}


@pytest.mark.parametrize("verb", sorted(VERBS))
def test_crafted_weights_file_never_runs(verb, data, tmp_path):
    marker = tmp_path / "marker"
    out = tmp_path / "run"
    name = RESUME_NAME.get(verb)
    # a resumed run reads OUT/latest.pt or OUT/checkpoint.pt; the others name the file
    evil = craft(out / name if name else tmp_path / "pytorch_model.bin", marker,
                 legacy=verb == "train-agent --pretrained")
    res = _syfis(*VERBS[verb](evil, data.root, out))
    _refused(res, evil, marker)


def test_checkpoints_syfis_writes_hold_only_tensors_and_plain_values(tmp_path):
    import numpy as np

    from syfis.runtime.checkpointing import rng_state, save_checkpoint_file, set_rng_state

    np.random.seed(3)
    np.random.randn()  # a cached Gaussian is part of numpy's state
    path = save_checkpoint_file(tmp_path / "c.pt", {"format": "x", "rng": [rng_state()]})
    ahead = (np.random.randn(), np.random.rand(), torch.rand(1).item())
    ckpt = torch.load(path, weights_only=True)  # raises on anything but tensors and plain values
    set_rng_state(ckpt["rng"][0])
    assert (np.random.randn(), np.random.rand(), torch.rand(1).item()) == ahead


def test_safetensors_weights_are_read(tmp_path):
    from safetensors.torch import save_file

    state = {"bert.embeddings.word_embeddings.weight": torch.arange(6.0).reshape(3, 2)}
    save_file(state, tmp_path / "model.safetensors")
    got = read_weights(tmp_path / "model.safetensors", "hint")
    assert set(got) == set(state) and torch.equal(got["bert.embeddings.word_embeddings.weight"],
                                                  state["bert.embeddings.word_embeddings.weight"])
    (tmp_path / "cut.safetensors").write_bytes((tmp_path / "model.safetensors").read_bytes()[:20])
    with pytest.raises(DataError, match="cannot read this .safetensors file, it is damaged or truncated"):
        read_weights(tmp_path / "cut.safetensors", "hint")


def test_a_plain_pickle_is_refused_too(tmp_path):
    marker = tmp_path / "marker"
    path = tmp_path / "w.pkl"
    path.write_bytes(pickle.dumps({"x": Payload(marker)}, protocol=2))
    with pytest.raises(DataError, match="holds a Python object"):
        read_weights(path, "hint")
    assert not marker.exists()


def test_checkpoints_from_before_plain_rng_states_still_load_and_resume(tmp_path):
    """Older checkpoints hold numpy's RNG state as an array (and Python's as tuples): they load with
    weights_only and restore the same draws."""
    import random

    import numpy as np

    from syfis.runtime.checkpointing import load_checkpoint_file, set_rng_state

    np.random.seed(5)
    random.seed(5)
    legacy = {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}
    path = tmp_path / "old.pt"
    torch.save({"format": "x", "rng": [legacy]}, path)
    ahead = (np.random.rand(), random.random())
    ckpt = load_checkpoint_file(path, "x", "test", "hint")
    set_rng_state(ckpt["rng"][0])
    assert (np.random.rand(), random.random()) == ahead
