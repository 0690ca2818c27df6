"""The shared progress helper: plain timed lines off a terminal, with rate and ETA (hand-computed)."""

from __future__ import annotations

import io

import pytest
from rich.console import Console

from syfis.errors import SyfisError
from syfis.runtime.progress import JobProgress, every_seconds, format_duration, plain_line, set_every_seconds


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_plain_lines_every_n_seconds_with_rate_and_eta():
    buf, clock = io.StringIO(), Clock()
    console = Console(file=buf, force_terminal=False, width=40)
    with JobProgress("train-agent", 100, completed=20, unit="iterations", console=console, every=10,
                     clock=clock) as p:
        clock.t += 4
        p.update(30)  # 4 s < 10 s: no line
        clock.t += 6
        p.update(45, info="loss 1.500")  # 25 done in 10 s: 2.5/s, 55 left: 22 s
        clock.t += 5
        p.update(50)  # 5 s since the last line: no line
        clock.t += 5
        p.update(60)  # 40 in 20 s: 2/s, 40 left: 20 s
        clock.t += 1
        p.update(70)  # 1 s since the last line: none until the end
    lines = buf.getvalue().splitlines()
    assert lines == [
        "train-agent: 20/100 iterations (20%), - iterations/s, ETA -:--:--",
        "train-agent: 45/100 iterations (45%), 2.50 iterations/s, ETA 0:00:22 loss 1.500",
        "train-agent: 60/100 iterations (60%), 2.00 iterations/s, ETA 0:00:20 loss 1.500",
        # the end line: 50 in 21 s = 2.38/s, 30 left / (50/21) = 12.6 s; lines are not wrapped at 40
        "train-agent: 70/100 iterations (70%), 2.38 iterations/s, ETA 0:00:13 loss 1.500",
    ]


def test_no_total_and_durations():
    assert plain_line("build", 7, None, "rows", 0.5) == "build: 7 rows, 0.50 rows/s"
    assert format_duration(3725.4) == "1:02:05" and format_duration(float("inf")) == "-:--:--"


def test_interval_comes_from_the_option_then_the_environment(monkeypatch):
    monkeypatch.delenv("SYFIS_PROGRESS_SECONDS", raising=False)
    assert every_seconds() == 30.0
    monkeypatch.setenv("SYFIS_PROGRESS_SECONDS", "2.5")
    assert every_seconds() == 2.5
    set_every_seconds(0.25)
    try:
        assert every_seconds() == 0.25
    finally:
        set_every_seconds(None)
    monkeypatch.setenv("SYFIS_PROGRESS_SECONDS", "soon")
    with pytest.raises(SyfisError, match="SYFIS_PROGRESS_SECONDS='soon'"):
        every_seconds()
    with pytest.raises(SyfisError, match="positive"):
        set_every_seconds(0)


def test_terminal_gets_a_bar_not_lines():
    buf = io.StringIO()
    console = Console(file=buf, force_terminal=True, width=100)
    with JobProgress("build", 10, console=console, every=0.0) as p:
        p.update(10)
    assert "build: 10/10" not in buf.getvalue()  # a rich bar, not the plain lines
    assert "10/10" in buf.getvalue()
