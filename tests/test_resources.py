"""The curated vocabularies are found wherever syfis is installed from."""

from __future__ import annotations

import json

from syfis.io.resources import vocab_dir


def test_vocab_dir_holds_the_shipped_vocabularies():
    folder = vocab_dir()
    motion = json.loads((folder / "motion_verbs.json").read_text(encoding="utf-8"))
    assert set(motion["categories"]) == {"FORWARD", "LEFT", "RIGHT", "UP", "DOWN", "STOP"}
    labels = [line for line in (folder / "landmarks.txt").read_text(encoding="utf-8").splitlines()
              if line and not line.startswith("#")]
    assert len(labels) > 100
