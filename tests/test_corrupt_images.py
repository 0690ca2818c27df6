"""Corrupt view images: `inspect --html` still writes its page (tiles marked, files named once in the
summary) and `validate --images` reports each undecodable file. Real processes, as a user runs them."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from conftest import REPO
from test_inspect_fixtures import fake_rows, write_fake_dataset
from test_inspect_report import write_fake_views
from test_validate import clean_dir  # noqa: F401  (the fixture)

ENV = {**os.environ, "COLUMNS": "200", "PYTHONPATH": str(REPO)}


def _syfis(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "syfis.cli.app", *map(str, args)], capture_output=True,
                          text=True, env=ENV, cwd=REPO, timeout=120)


def _corrupt(views: Path) -> tuple[set[str], set[str]]:
    """Truncate the even-numbered views to half their bytes, overwrite the odd ones with text."""
    truncated, garbage = set(), set()
    for path in sorted(views.rglob("*.jpg")):
        if int(path.stem) % 2 == 0:
            data = path.read_bytes()
            path.write_bytes(data[: len(data) // 2])
            truncated.add(str(path))
        else:
            path.write_text("garbage\n")
            garbage.add(str(path))
    return truncated, garbage


def test_inspect_html_survives_corrupt_views_and_names_each_once(tmp_path):
    dataset = write_fake_dataset(tmp_path / "ds")
    rows = fake_rows("train", 10) + fake_rows("val_seen", 5)
    views = write_fake_views(tmp_path / "views", rows)
    truncated, garbage = _corrupt(views)
    assert truncated and garbage
    page = tmp_path / "r.html"
    res = _syfis("inspect", dataset, "--html", page, "--samples", 6, "--views", views, "--seed", 1,
                 "--viewpoint", "vp3_1")
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    html = page.read_text()
    assert "data:image/jpeg" not in html  # every image is broken: none was embedded
    tiles = re.findall(r'<div class="noimg unreadable" title="([^"]+)">unreadable image · view (\d+)</div>',
                       html)
    assert tiles and all(Path(p).stem == ix for p, ix in tiles)
    summary = html.split("<h2>Distributions</h2>")[0]
    listed = re.findall(r"<li><code>([^<]+)</code> \((\w+)", summary)
    names = [p for p, _ in listed]
    assert sorted(set(names)) == names  # each file once, sorted
    assert set(names) == {p for p, _ in tiles}  # exactly the files the page tried to show
    kinds = dict(listed)
    assert {kinds[p] for p in names if p in garbage} == {"UnidentifiedImageError"}
    assert {kinds[p] for p in names if p in truncated} == {"OSError"}
    assert f"{len(names)} view image(s) could not be decoded" in summary
    assert f"{len(names)} view image(s) could not be decoded" in res.stderr


def test_validate_images_decodes_and_names_each_bad_file(clean_dir, tmp_path):  # noqa: F811
    # the fixture's 36 views of house/b are 4-byte stubs: they pass without --images, fail with it
    plain = _syfis("validate", "--data-dir", clean_dir)
    assert plain.returncode == 0 and "OK: 0 errors" in plain.stdout, plain.stdout
    import shutil

    from PIL import Image

    root = tmp_path / "data"
    shutil.copytree(clean_dir, root)
    folder = root / "views" / "house" / "b"
    for ix in range(36):
        (folder / f"{ix}.png").unlink()
        Image.new("RGB", (64, 48), (ix, 2 * ix, 3 * ix)).save(folder / f"{ix}.png")
    good = (folder / "5.png").read_bytes()
    (folder / "5.png").write_bytes(good[: len(good) // 2])
    (folder / "9.png").write_text("not an image")
    res = _syfis("validate", "--data-dir", root, "--images")
    assert res.returncode == 1, res.stdout
    errors = [line for line in res.stdout.splitlines() if line.startswith("error ")]
    assert len(errors) == 2, res.stdout
    assert errors[0].startswith("error views/house/b/5.png: view image cannot be decoded (")
    assert errors[1].startswith("error views/house/b/9.png: view image cannot be decoded (Unidentified")
    assert "2 errors" in res.stdout
    assert _syfis("validate", "--data-dir", root).returncode == 0  # not decoded without --images
