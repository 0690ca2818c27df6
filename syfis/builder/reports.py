"""What each stage of a build took in, passed on and dropped (by reason), and its time and memory."""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field

from syfis.counts import Counts


@dataclass
class StageReport:
    """What one stage took in, passed on, and dropped (by reason)."""

    name: str
    inputs: int = 0
    outputs: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    seconds: float = 0.0
    examples: dict[str, str] = field(default_factory=dict)
    peak_rss_mb: float = 0.0  # of this process, when the stage ended
    # CPU seconds (user + sys, all threads; for the shard stage summed over the worker processes):
    # on a shared machine wall seconds depend on the load, CPU seconds much less.
    cpu_seconds: float = 0.0

    def count(self, dropped: Counts) -> None:
        self.dropped, self.examples = dropped.sorted_counts(), dropped.first_examples()


class Reports:
    """The stage reports of one build, in pipeline order; :meth:`timed` adds a stretch of work."""

    def __init__(self) -> None:
        self.stages: dict[str, StageReport] = {}

    def __getitem__(self, name: str) -> StageReport:
        if name not in self.stages:
            self.stages[name] = StageReport(name)
        return self.stages[name]

    @contextmanager
    def timed(self, name: str):
        """Time a stretch of stage ``name`` (stages that run interleaved, chunk by chunk, add up)."""
        import resource

        report = self[name]
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            yield report
        finally:
            report.seconds += time.perf_counter() - wall
            report.cpu_seconds = round(report.cpu_seconds + time.process_time() - cpu, 3)
            report.peak_rss_mb = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)

    def as_list(self) -> list[dict]:
        return [asdict(s) for s in self.stages.values()]
