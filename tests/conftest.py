"""Fixtures shared by the test suite.

``shared_data`` is the real R2R / Matterport3D data at ../shared/data (tests skip when it is absent);
unit tests build their own data, mostly from the sample world.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("SYFIS_SHARED_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not (SHARED_DATA / "connectivity").is_dir():
        pytest.skip(f"real data not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture
def cli_runner():
    from typer.testing import CliRunner

    return CliRunner()


def run_cli(*args: str):
    """Invoke the syfis app in-process and return the click Result."""
    from typer.testing import CliRunner

    from syfis.cli.app import app

    return CliRunner().invoke(app, [str(a) for a in args])


# --- sample world (syfis.sample) --------------------------------------------------------------------


@pytest.fixture(scope="session")
def sample_world(tmp_path_factory):
    """The default sample world (no images, no features), built once per test session."""
    from syfis.sample import build_sample_world

    return build_sample_world(tmp_path_factory.mktemp("sample_world") / "world")


@pytest.fixture(scope="session")
def sample_world_full(tmp_path_factory):
    """A smaller sample world with view images and per-view features (1 train and 1 unseen house, no test)."""
    from syfis.sample import build_sample_world

    return build_sample_world(tmp_path_factory.mktemp("sample_world_full") / "world", num_train_houses=1,
                              num_unseen_houses=1, num_test_houses=0, paths_per_house=10,
                              val_seen_paths_per_house=4, images=True, features=True)
