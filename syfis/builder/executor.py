"""Run a task over items in worker processes: the only place of the builder that knows about processes.

Workers are forked, so the task (a callable holding the build's read-only tables) reaches them as
the ``Process`` argument, sharing the parent's pages, without pickling and without any module-level
state. Items go out and results come back through queues; a failing item stops the run and its
exception is raised in the parent, and a worker that dies (killed, out of memory) is reported.
"""

from __future__ import annotations

import multiprocessing
import pickle
import queue
from collections.abc import Callable, Iterator, Sequence

from syfis.errors import SyfisError


def _serve(task: Callable, todo, done) -> None:
    while True:
        item = todo.get()
        if item is None:
            return
        try:
            done.put(("ok", task(item)))
        except BaseException as e:  # noqa: BLE001 - every failure goes back to the parent
            try:  # pickled (and checked) here: the queue pickles in a thread, where a failure is lost
                payload = pickle.dumps(e)
                pickle.loads(payload)
            except Exception:  # an exception that does not survive pickling travels as its message
                text = str(e) if isinstance(e, SyfisError) else f"{type(e).__name__}: {e}"
                payload = pickle.dumps(SyfisError(text))
            done.put(("error", payload))
            return


class Executor:
    """``task(item)`` for every item in ``workers`` forked processes; :meth:`results` in finishing order.

    The processes are forked in the constructor — before the caller starts any thread (a progress
    display), since forking a threaded process is unsafe.
    """

    def __init__(self, task: Callable, items: Sequence, workers: int) -> None:
        self.items = list(items)
        ctx = multiprocessing.get_context("fork")
        self._todo, self._done = ctx.Queue(), ctx.Queue()
        count = max(1, min(workers, len(self.items)))
        self._procs = [ctx.Process(target=_serve, args=(task, self._todo, self._done), daemon=True)
                       for _ in range(count)]
        for p in self._procs:
            p.start()
        for item in [*self.items, *([None] * count)]:  # after the fork: the queue's feeder is a thread
            self._todo.put(item)

    def results(self) -> Iterator:
        try:
            for _ in self.items:
                while True:
                    try:
                        kind, value = self._done.get(timeout=1.0)
                        break
                    except queue.Empty:
                        dead = [p for p in self._procs if p.exitcode not in (None, 0)]
                        if dead or all(p.exitcode is not None for p in self._procs):
                            code = dead[0].exitcode if dead else 0
                            raise SyfisError(
                                f"a build worker died (exit code {code}; out of memory?): "
                                "rerun with fewer --workers; complete shards are kept"
                            ) from None
                if kind == "error":
                    raise pickle.loads(value)
                yield value
        finally:
            for p in self._procs:
                if p.is_alive():
                    p.terminate()
                p.join()
