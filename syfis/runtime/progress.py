"""Progress of long jobs: a rich bar on a terminal, plain timed lines otherwise (nohup, Slurm, pipes).

A rich bar on a stream that is not a terminal prints nothing until the job ends, so a batch log shows a
silent job for hours. Here, when the console is not a terminal, one plain line is printed when the job
starts and then every ``every_seconds()`` seconds (``--progress-every`` or ``SYFIS_PROGRESS_SECONDS``,
default 30), with the rate and the time left, and one when it ends. Every long verb uses this one helper.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable

from rich.console import Console

ENV_SECONDS = "SYFIS_PROGRESS_SECONDS"
DEFAULT_SECONDS = 30.0

_configured: float | None = None


def set_every_seconds(seconds: float | None) -> None:
    """Set the interval between plain progress lines for this process (``None``: back to the default)."""
    global _configured
    if seconds is not None and not (seconds > 0 and math.isfinite(seconds)):
        from syfis.errors import SyfisError

        raise SyfisError(f"--progress-every must be a positive number of seconds, got {seconds}")
    _configured = seconds


def every_seconds() -> float:
    """Seconds between plain progress lines: the configured ones, else $SYFIS_PROGRESS_SECONDS, else 30."""
    if _configured is not None:
        return _configured
    raw = os.environ.get(ENV_SECONDS, "").strip()
    if raw:
        try:
            value = float(raw)
        except ValueError:
            value = -1.0
        if value > 0 and math.isfinite(value):
            return value
        from syfis.errors import SyfisError

        raise SyfisError(f"${ENV_SECONDS}={raw!r} is not a positive number of seconds")
    return DEFAULT_SECONDS


def format_duration(seconds: float) -> str:
    """``H:MM:SS`` (``-:--:--`` when unknown)."""
    if not math.isfinite(seconds) or seconds < 0:
        return "-:--:--"
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def plain_line(label: str, done: int, total: int | None, unit: str, rate: float, info: str = "") -> str:
    """One progress line, e.g. ``train-agent: 40/100 iterations (40%), 2.50 iterations/s, ETA 0:00:24``."""
    if total:
        head = f"{label}: {done:,}/{total:,} {unit} ({100 * done / total:.0f}%)"
    else:
        head = f"{label}: {done:,} {unit}"
    parts = [head, f"{rate:.2f} {unit}/s" if rate > 0 else f"- {unit}/s"]
    if total:
        parts.append("ETA " + format_duration((total - done) / rate if rate > 0 else math.inf))
    line = ", ".join(parts)
    return f"{line} {info}".rstrip()


class JobProgress:
    """Context manager: ``with JobProgress("build train", total, unit="trajectories") as p: p.advance(n)``.

    ``completed`` is where a resumed job starts; the rate counts only the work done in this process.
    """

    def __init__(self, label: str, total: int | None, *, completed: int = 0, unit: str = "steps",
                 console: Console | None = None, enabled: bool = True, every: float | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.label, self.total, self.unit = label, total, unit
        self.done = self._start = completed
        self.info = ""
        self.console = console if console is not None else Console()
        self.enabled = enabled
        self.every = every if every is not None else every_seconds()
        self._clock = clock
        self._bar = None
        self._task = None
        self._t0 = self._last = 0.0
        self._printed_at = -1

    @property
    def plain(self) -> bool:
        return not self.console.is_terminal

    def __enter__(self) -> JobProgress:
        self._t0 = self._last = self._clock()
        if not self.enabled:
            return self
        if self.plain:
            self._print()
        else:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn(self.unit), TimeRemainingColumn(),
                                 TextColumn("{task.fields[info]}"), console=self.console)
            self._bar.start()
            self._task = self._bar.add_task(self.label, total=self.total, completed=self.done, info="")
        return self

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
        elif self.enabled and self.plain and self._printed_at != self.done:
            self._print()

    def rate(self) -> float:
        elapsed = self._clock() - self._t0
        return (self.done - self._start) / elapsed if elapsed > 0 else 0.0

    def advance(self, n: int = 1, info: str | None = None) -> None:
        self.update(self.done + n, info)

    def update(self, completed: int, info: str | None = None) -> None:
        self.done = completed
        if info is not None:
            self.info = info
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.update(self._task, completed=completed, info=self.info)
        elif self._clock() - self._last >= self.every:
            self._print()

    def _print(self) -> None:
        self._last = self._clock()
        self._printed_at = self.done
        self.console.print(plain_line(self.label, self.done, self.total, self.unit, self.rate(), self.info),
                           markup=False, highlight=False, soft_wrap=True)
        self.console.file.flush()
