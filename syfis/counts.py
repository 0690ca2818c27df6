"""Counted reasons: how many items a stage dropped (or skipped) for each named reason, with examples.

One type for every "skipped with a reason" report (build stages, the environment's episode loader,
the translator's reader), so that summaries and ``meta/info.json`` print them alike.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

MAX_EXAMPLES = 3


@dataclass
class Counts:
    """reason → count, plus the first few examples of each reason (in the order they were met).

    Always truthy, also when empty (``skips = skips or Counts()`` must keep a caller's empty report).
    """

    counts: dict[str, int] = field(default_factory=dict)
    examples: dict[str, list[str]] = field(default_factory=dict)
    max_examples: int = MAX_EXAMPLES

    def add(self, reason: str, example: str | None = None, n: int = 1) -> None:
        if n <= 0:
            return
        self.counts[reason] = self.counts.get(reason, 0) + n
        if example is not None:
            kept = self.examples.setdefault(reason, [])
            if len(kept) < self.max_examples:
                kept.append(example)

    def update(self, other: Counts | Mapping[str, int]) -> None:
        """Add ``other``'s counts (and, while room is left, its examples)."""
        if isinstance(other, Counts):
            for reason, n in other.counts.items():
                self.add(reason, n=n)
                for ex in other.examples.get(reason, []):
                    kept = self.examples.setdefault(reason, [])
                    if len(kept) < self.max_examples:
                        kept.append(ex)
        else:
            for reason, n in other.items():
                self.add(reason, n=int(n))

    def __getitem__(self, reason: str) -> int:
        return self.counts.get(reason, 0)

    def __iter__(self) -> Iterator[str]:
        return iter(self.counts)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def sorted_counts(self) -> dict[str, int]:
        """reason → count, reasons in alphabetical order (the order reports print)."""
        return dict(sorted(self.counts.items()))

    def first_examples(self) -> dict[str, str]:
        """reason → its first example."""
        return {reason: kept[0] for reason, kept in self.examples.items() if kept}
