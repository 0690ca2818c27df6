"""Stop a training loop cleanly on Ctrl-C (SIGINT) or SIGTERM (Slurm pre-emption, ``kill``).

Inside ``with StopOnSignal() as stop:`` the first SIGINT/SIGTERM only sets ``stop.signal``; the loop checks
``stop.requested()`` after each step, saves a checkpoint and raises :class:`Interrupted`, which the
CLI prints as one line naming what was saved and the command that resumes. A second signal interrupts at
once (the default behaviour), for a loop stuck in a long step.
"""

from __future__ import annotations

import signal
import threading

from syfis.errors import SyfisError

HANDLED = (signal.SIGINT, signal.SIGTERM)


class Interrupted(SyfisError):
    """A job stopped on a signal after keeping its work; ``exit_code`` is the shell's 128 + signal number."""

    label = "stopped"

    def __init__(self, message: str, signum: int) -> None:
        super().__init__(message)
        self.exit_code = 128 + signum


class StopOnSignal:
    """Turns the first SIGINT/SIGTERM into a request to stop; restores the old handlers on exit."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self._old: dict[int, object] = {}

    def __enter__(self) -> StopOnSignal:
        # signal handlers can only be set from the main thread (a loop run from a worker thread just
        # keeps the default behaviour)
        if threading.current_thread() is threading.main_thread():
            for sig in HANDLED:
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()

    def _handle(self, signum: int, frame) -> None:
        if self.signal is None:
            self.signal = signum
            return
        # second signal: give up waiting for the step to end
        self.__exit__()
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        signal.raise_signal(signum)

    @property
    def name(self) -> str:
        return signal.Signals(self.signal).name if self.signal is not None else ""

    def requested(self, world: int = 1) -> bool:
        """Whether any process of the job was signalled; with ``world > 1`` all ranks agree (one
        all-reduce), so they stop at the same step and the checkpoint's collectives line up."""
        flag = self.signal is not None
        if world <= 1:
            return flag
        import torch
        import torch.distributed as tdist

        t = torch.tensor([1 if flag else 0], dtype=torch.int32)
        if tdist.get_backend() == "nccl":
            t = t.cuda()
        tdist.all_reduce(t, op=tdist.ReduceOp.MAX)
        if int(t.item()) and self.signal is None:
            self.signal = signal.SIGTERM  # another rank was signalled: stop as if pre-empted too
        return bool(int(t.item()))

    def interrupted(self, saved: str, resume: str) -> Interrupted:
        """The error to raise once the checkpoint is saved."""
        return Interrupted(f"interrupted by {self.name}: saved {saved}; resume with: {resume}",
                                   self.signal or signal.SIGINT)


def resume_command(flag: str = "--resume") -> str:
    """The command line of this process as ``syfis ...`` with ``--resume`` added (once)."""
    import shlex
    import sys

    args = [a for a in sys.argv[1:]]
    if flag not in args:
        args.append(flag)
    return shlex.join(["syfis", *args])
