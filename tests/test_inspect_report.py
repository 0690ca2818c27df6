"""`syfis inspect --html`: a self-contained page whose step cards show the right views.

The fake views are flat-coloured per view index, so a card's "target" image can be checked against
the colour of the view the row names; a browser test renders the page with headless Chromium.
"""

from __future__ import annotations

import base64
import io
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import run_cli
from PIL import Image
from test_inspect_fixtures import fake_rows, write_fake_dataset

VIEWS36_SCAN = "17DRP5sb8fy"
VIEWS36_VIEWPOINT = "10c252c90fa24ef3b698c6f54d984c5c"
FIGURE = re.compile(
    r'<figure class="(?P<role>[a-z]*)" data-view="(?P<ix>\d+)">'
    r'(?:<img alt="[^"]*" src="data:image/jpeg;base64,(?P<b64>[A-Za-z0-9+/=]+)">|<div class="noimg">)'
)


def colour_of(ix: int) -> tuple[int, int, int]:
    return (ix * 7 % 256, 255 - ix * 7, (ix * 53) % 256)


def write_fake_views(root: Path, rows: list[dict]) -> Path:
    for row in rows:
        folder = root / row["scan"] / row["viewpoint"]
        folder.mkdir(parents=True, exist_ok=True)
        for ix in set(row["candidate_views"]) | {row["agent_view"]}:
            if not (folder / f"{ix}.jpg").exists():
                Image.new("RGB", (320, 240), colour_of(ix)).save(folder / f"{ix}.jpg", quality=95)
    return root


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    base = tmp_path_factory.mktemp("report")
    dataset = write_fake_dataset(base / "ds")
    views = write_fake_views(base / "views", fake_rows("train", 10) + fake_rows("val_seen", 5))
    page = base / "report.html"
    result = run_cli(
        "inspect",
        dataset,
        "--html",
        page,
        "--samples",
        "6",
        "--views",
        views,
        "--mentions",
        "kitchen",
        "--seed",
        "1",
    )
    assert result.exit_code == 0, result.output
    return page


def _decode(b64: str) -> Image.Image:
    return Image.open(io.BytesIO(base64.b64decode(b64))).convert("RGB")


def test_page_is_self_contained(report):
    html = report.read_text()
    assert html.startswith("<!DOCTYPE html>")
    # Nothing to fetch: no external URLs in src/href, no <link> or <script src>.
    assert not re.search(r'(?:src|href)\s*=\s*["\'](?!data:|#)', html)
    assert "<link" not in html and "<script" not in html
    assert html.count("<svg") >= 4  # categories, landmarks, distinctive, verbs (+ mentions)
    for title in (
        "Motion category of each step",
        "Most frequent positive landmarks",
        "Distinctive-landmark frequency",
        "Positive landmarks when the instruction mentions",
    ):
        assert title in html
    assert html.count("<section class='card'>") == 6
    assert "<mark>kitchen</mark>" in html or "<mark>Kitchen</mark>" in html


def test_cards_show_the_named_views_with_the_target_marked(report):
    html = report.read_text()
    cards = html.split("<section class='card'>")[1:]
    for card in cards:
        figures = list(FIGURE.finditer(card))
        assert figures and all(f.group("b64") for f in figures)  # every view image was found and embedded
        targets = [f for f in figures if f.group("role") == "target"]
        assert len(targets) == 1
        target_view = int(re.search(r"target view (\d+)", card).group(1))
        stop = "STOP</span>" in card
        agent_view = int(re.search(r"agent view (\d+)", card).group(1))
        assert int(targets[0].group("ix")) == (agent_view if stop else target_view)
        for f in figures:
            image = _decode(f.group("b64"))
            assert image.size == (160, 120)
            mean = [sum(c) / len(c) for c in zip(*image.getdata(), strict=True)]
            want = colour_of(int(f.group("ix")))
            assert all(abs(m - w) < 6 for m, w in zip(mean, want, strict=True)), (f.group("ix"), mean, want)


def test_without_views_the_cards_say_so(tmp_path):
    dataset = write_fake_dataset(tmp_path / "ds")
    page = tmp_path / "r.html"
    assert run_cli("inspect", dataset, "--html", page, "--samples", "2").exit_code == 0
    html = page.read_text()
    assert "no image · view" in html and "data:image/jpeg" not in html
    assert "pass --views DIR" in html


def _screenshot(page: Path, tmp_path: Path) -> Image.Image:
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    shot = tmp_path / "shot.png"
    subprocess.run(
        [
            chromium,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-quic",
            f"--user-data-dir={tmp_path / 'profile'}",
            f"--screenshot={shot}",
            "--window-size=1280,2000",
            page.resolve().as_uri(),
        ],
        check=True,
        capture_output=True,
        timeout=90,
    )
    return Image.open(shot).convert("RGB")


def test_page_renders_in_headless_chromium(report, tmp_path):
    image = _screenshot(report, tmp_path)
    assert image.size == (1280, 2000)
    colours = image.getcolors(maxcolors=1 << 20)
    assert colours is not None and len(colours) > 300  # charts, text and views, not a blank page
    dominant = max(colours)[0] / (image.width * image.height)
    assert dominant < 0.9


@pytest.mark.shared_data
def test_real_matterport_views_for_the_views36_viewpoint(shared_data, tmp_path):
    views36 = shared_data / "mp3d_views" / "views36"
    if not (views36 / VIEWS36_SCAN / f"{VIEWS36_VIEWPOINT}_rgb").is_dir():
        pytest.skip("views36 viewpoint not in the shared data")
    dataset = write_fake_dataset(tmp_path / "ds", viewpoint_zero=VIEWS36_VIEWPOINT, scan=VIEWS36_SCAN)
    page = tmp_path / "r.html"
    result = run_cli(
        "inspect",
        dataset,
        "--html",
        page,
        "--samples",
        "3",
        "--views",
        views36,
        "--viewpoint",
        VIEWS36_VIEWPOINT,
    )
    assert result.exit_code == 0, result.output
    card = page.read_text().split("<section class='card'>")[1]
    assert f"viewpoint {VIEWS36_VIEWPOINT}" in card
    figures = list(FIGURE.finditer(card))
    assert len(figures) >= 3 and all(f.group("b64") for f in figures)
    for f in figures:
        photo = _decode(f.group("b64"))
        assert photo.size == (160, 120)
        assert len(photo.getcolors(maxcolors=1 << 16) or range(1 << 16)) > 1000  # a photograph, not a fill
    # The embedded target image is the downscaled real view the row names.
    target = next(f for f in figures if f.group("role") == "target")
    original = Image.open(views36 / VIEWS36_SCAN / f"{VIEWS36_VIEWPOINT}_rgb" / f"{target.group('ix')}.jpg")
    expected = original.convert("RGB").resize((160, 120))
    got = _decode(target.group("b64"))
    diff = sum(
        abs(a - b)
        for pa_, pb in zip(got.getdata(), expected.getdata(), strict=True)
        for a, b in zip(pa_, pb, strict=True)
    ) / (160 * 120 * 3)
    assert diff < 12


PANO_CELL = re.compile(
    r"<td class='(?P<role>[a-z]*)' data-view='(?P<ix>\d+)'>"
    r'(?:<img alt="[^"]*" src="data:image/jpeg;base64,(?P<b64>[A-Za-z0-9+/=]+)">|<div)'
)


def test_viewpoint_panorama_marks_the_steps_views(tmp_path):
    dataset = write_fake_dataset(tmp_path / "ds")
    rows = fake_rows("train", 10)
    views = write_fake_views(tmp_path / "views", rows)
    at = next(r for r in rows if r["viewpoint"] == "vp3_1")
    page = tmp_path / "r.html"
    result = run_cli(
        "inspect", dataset, "--split", "train", "--html", page, "--views", views, "--viewpoint", "vp3_1"
    )
    assert result.exit_code == 0, result.output
    html = page.read_text()
    assert "Viewpoint vp3_1 · scan scanA" in html and "1 SyFiS step(s) at this viewpoint" in html
    cells = {int(m.group("ix")): m for m in PANO_CELL.finditer(html)}
    assert sorted(cells) == list(range(36))
    assert {ix for ix, m in cells.items() if m.group("role") == "target"} == {at["target_view"]}
    assert {ix for ix, m in cells.items() if m.group("role") == "candidate"} == set(at["candidate_views"]) - {
        at["target_view"]
    }
    # --where viewpoint=VP gives the same panorama, and the only card is the step at VP.
    where_page = tmp_path / "w.html"
    args = ("--split", "train", "--html", where_page, "--views", views, "--where", "viewpoint=vp3_1")
    assert run_cli("inspect", dataset, *args).exit_code == 0
    where_html = where_page.read_text()
    assert where_html.count("<section class='card'>") == 1 and "Viewpoint vp3_1 · scan scanA" in where_html
    # Only the step's own views were written as fake images; each is the colour of its index.
    for ix, m in cells.items():
        assert bool(m.group("b64")) == (ix in set(at["candidate_views"]) | {at["agent_view"]})
        if m.group("b64"):
            mean = [sum(c) / len(c) for c in zip(*_decode(m.group("b64")).getdata(), strict=True)]
            assert all(abs(a - b) < 6 for a, b in zip(mean, colour_of(ix), strict=True))


@pytest.mark.shared_data
def test_real_r2r_build_validates_and_shows_the_views36_viewpoint(shared_data, tmp_path):
    """Done-when of issue #6 on ../shared/data: the val_seen build validates, and the report shows the
    real Matterport3D views of the views36 viewpoint. That viewpoint carries no REVERIE object in any
    view, so the paper's rule makes no step there; the panorama says so and still shows its 36 views. (The
    default rule gives every step a row, and `syfis inspect --validate` passes on it too: see
    test_default_rule_real_build_validates.)"""
    views36 = shared_data / "mp3d_views" / "views36"
    if not (views36 / VIEWS36_SCAN / f"{VIEWS36_VIEWPOINT}_rgb").is_dir():
        pytest.skip("views36 viewpoint not in the shared data")
    out = tmp_path / "syfis-real"
    built = run_cli(
        "build", "--data-dir", shared_data, "--split", "val_seen", "--detector", "annotations", "--out", out,
        "--landmark-rule", "paper",
    )
    assert built.exit_code == 0, built.output
    checked = run_cli("inspect", out, "--validate")
    assert checked.exit_code == 0, checked.output
    page = tmp_path / "r.html"
    result = run_cli(
        "inspect",
        out,
        "--html",
        page,
        "--viewpoint",
        VIEWS36_VIEWPOINT,
        "--samples",
        "3",
        "--mentions",
        "kitchen",
    )
    assert result.exit_code == 0, result.output
    html = page.read_text()
    assert "found no landmark in any of its views" in html  # labels read from the build's landmark table
    cells = list(PANO_CELL.finditer(html))
    assert len(cells) == 36 and all(c.group("b64") for c in cells)  # views found via the recorded data dir
    photo = _decode(next(c for c in cells if c.group("ix") == "0").group("b64"))
    assert photo.size == (100, 75) and len(photo.getcolors(maxcolors=1 << 16) or range(1 << 16)) > 1000
    original = Image.open(views36 / VIEWS36_SCAN / f"{VIEWS36_VIEWPOINT}_rgb" / "0.jpg").convert("RGB")
    expected = original.resize((100, 75))
    diff = sum(
        abs(a - b)
        for pa_, pb in zip(photo.getdata(), expected.getdata(), strict=True)
        for a, b in zip(pa_, pb, strict=True)
    ) / (100 * 75 * 3)
    assert diff < 12  # the RGB view, not the semantic-label image beside it


def test_default_rule_real_build_validates(shared_data, tmp_path):
    """The default rule on ../shared/data: every step a row, the tiers in the report, --validate clean."""
    out = tmp_path / "syfis-real"
    built = run_cli("build", "--data-dir", shared_data, "--split", "val_seen", "--detector", "annotations",
                    "--out", out)
    assert built.exit_code == 0, built.output
    checked = run_cli("inspect", out, "--validate")
    assert checked.exit_code == 0, checked.output
    page = tmp_path / "r.html"
    assert run_cli("inspect", out, "--html", page, "--samples", "3").exit_code == 0
    html = page.read_text()
    assert "Rows per landmark tier" in html and "landmark tier motion_only" in html
