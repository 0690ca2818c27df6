"""Rough edges a new user hits (issue 15 item 10), each reproduced the way the user met it."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import torch
from conftest import REPO
from test_inspect_fixtures import write_fake_dataset

ENV = {**os.environ, "COLUMNS": "200", "PYTHONPATH": str(REPO), "HF_HUB_OFFLINE": "1"}


def _syfis(*args, columns: int = 200) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "syfis.cli.app", *map(str, args)], capture_output=True,
                          text=True, env={**ENV, "COLUMNS": str(columns)}, cwd=REPO, timeout=180)


def test_garbage_or_truncated_checkpoint_is_named_and_explained(tmp_path):
    garbage = tmp_path / "garbage.pt"
    garbage.write_text("garbage\n")
    res = _syfis("eval-agent", garbage)
    assert res.returncode == 1 and "Traceback" not in res.stderr
    assert "invalid literal" not in res.stderr
    assert f"{garbage}: not a checkpoint file: it begins with b'garb'" in res.stderr, res.stderr
    # a real checkpoint cut in half: named, and said to be damaged
    good = tmp_path / "good.pt"
    torch.save({"format": "x", "blob": torch.zeros(4096)}, good)
    cut = tmp_path / "cut.pt"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    res = _syfis("eval-translator", cut, "--data", tmp_path)
    assert res.returncode == 1 and "Traceback" not in res.stderr
    assert f"{cut}: cannot read checkpoint, the file is damaged or truncated" in res.stderr, res.stderr


def test_offline_download_is_one_summary_line(tmp_path):
    import socket

    with socket.socket() as sock:  # a port nobody listens on: every connection is refused at once
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    res = _syfis("download", "r2r", "--to", tmp_path / "data", "--base-url", f"http://127.0.0.1:{port}",
                 "--retries", 0)
    assert res.returncode == 1
    errors = [line for line in res.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, res.stderr
    assert errors[0].startswith(f"error: 95 files could not be fetched from http://127.0.0.1:{port}: ")
    assert "(first: connectivity/" in errors[0] and "run the same command again" in errors[0]
    assert "95 failed" in res.stdout


def test_readme_and_docs_download_into_the_same_data_dir():
    texts = [(REPO / "README.md").read_text()] + [p.read_text() for p in sorted((REPO / "docs").glob("*.md"))]
    targets = {t for text in texts for t in re.findall(r"syfis download r2r --to (\S+)", text)}
    assert targets == {"data/"}, targets


def test_long_paths_in_messages_are_never_cut(tmp_path):
    deep = tmp_path / ("a-rather-long-folder-name-" * 3) / "augmentation_paths.json"
    res = _syfis("paths", "--num", 2, "--out", deep, columns=40)
    assert res.returncode == 0, res.stderr
    assert f"to {deep}\n" in res.stdout, res.stdout  # the whole path on the line, not folded at 40


def test_html_angles_have_no_negative_zero_and_the_panorama_fits():
    from syfis.inspect import html

    assert [html._fmt(v) for v in (-0.3, -0.0, 0.4, -12.6, 29.5, None)] == ["0", "0", "0", "-13", "30", "–"]
    # the 12 heading columns share the panel's width (fixed layout) instead of overflowing it
    assert "table-layout:fixed" in html.CSS and "width:100%" in html.CSS.split(".pano table{")[1]


def test_inspect_summary_says_rows_per_trajectory(tmp_path):
    dataset = write_fake_dataset(tmp_path / "ds", layout={"train": (10, 2), "val_seen": (5, 1)})
    res = _syfis("inspect", dataset, "--json", tmp_path / "s.json")
    assert res.returncode == 0, res.stderr
    assert "steps/traj" not in res.stdout
    header = next(line for line in res.stdout.splitlines() if "rows/traj" in line)
    assert re.findall(r"[\w/]+", header)[:4] == ["split", "rows", "trajectories", "rows/traj"]
    import json

    summary = json.loads((tmp_path / "s.json").read_text())
    found = summary.get("summary", summary)
    # 15 trajectories of 4 rows each (tests/test_inspect_fixtures.py): 60 / 15 = 4
    assert found["rows_per_trajectory"] == 4.0 and "steps_per_trajectory" not in found
