"""Errors and problem reports that name the file, the record and what is wrong."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Problem:
    """One thing wrong with an input: where it is, what is wrong, and how to fix it."""

    file: str
    record: str
    reason: str
    hint: str = ""
    # "error": the input is wrong; "warning": suspicious or a documented, counted skip.
    severity: str = "error"

    @property
    def is_error(self) -> bool:
        return self.severity == "error"

    def to_dict(self) -> dict[str, str]:
        return {"file": self.file, "record": self.record, "reason": self.reason, "hint": self.hint,
                "severity": self.severity}

    def __str__(self) -> str:
        where = f"{self.file}" + (f" [{self.record}]" if self.record else "")
        text = f"{where}: {self.reason}"
        return f"{text} ({self.hint})" if self.hint else text


class SyfisError(Exception):
    """Base class of errors syfis reports to users without a traceback."""


class DataError(SyfisError, ValueError):
    """An input file is wrong. Carries the :class:`Problem` that says where and why."""

    def __init__(self, file: str | Path, record: str, reason: str, hint: str = "") -> None:
        self.problem = Problem(str(file), record, reason, hint)
        super().__init__(str(self.problem))


class ProblemSink:
    """Collects problems, or raises the first one when ``strict``.

    Readers take a sink so the same code serves strict loading (first problem is an error) and
    ``syfis validate`` (every problem is listed).
    """

    def __init__(self, strict: bool = True) -> None:
        self.strict = strict
        self.problems: list[Problem] = []

    def add(self, file: str | Path, record: str, reason: str, hint: str = "") -> None:
        if self.strict:
            raise DataError(file, record, reason, hint)
        self.problems.append(Problem(str(file), record, reason, hint))

    def warn(self, file: str | Path, record: str, reason: str, hint: str = "") -> None:
        """Record a warning (never raises, even when strict)."""
        self.problems.append(Problem(str(file), record, reason, hint, severity="warning"))

    def extend(self, problems: list[Problem]) -> None:
        """Take over problems found elsewhere; a strict sink raises the first error among them."""
        for p in problems:
            if self.strict and p.is_error:
                raise DataError(p.file, p.record, p.reason, p.hint)
            self.problems.append(p)

    @property
    def errors(self) -> list[Problem]:
        return [p for p in self.problems if p.is_error]

    @property
    def warnings(self) -> list[Problem]:
        return [p for p in self.problems if not p.is_error]

    def __len__(self) -> int:
        return len(self.problems)
