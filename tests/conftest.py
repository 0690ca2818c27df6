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

    from cli.app import app

    return CliRunner().invoke(app, [str(a) for a in args])
