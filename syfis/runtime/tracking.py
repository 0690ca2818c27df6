"""Experiment tracking for the training verbs: TensorBoard event files beside ``log.jsonl``, and Weights &
Biases with ``--wandb`` (docs/cli.md "Tracking" lists the names logged).

``log.jsonl`` stays each loop's own record (every value, machine-readable); a :class:`Tracker` sends the
same numbers as scalars to the tools researchers watch. Only rank 0 tracks. The event files go straight
into the run folder, so ``tensorboard --logdir runs/`` shows every run under its folder's name.
"""

from __future__ import annotations

import atexit
import math
import os
import time
from collections.abc import Mapping
from pathlib import Path

from syfis.errors import SyfisError

WANDB_ID_FILE = "wandb-run-id.txt"  # the run's wandb id, so --resume continues the same wandb run


def require_wandb():
    """The wandb module, or a one-line error saying how to install it (checked before training starts)."""
    try:
        import wandb
    except ImportError:
        raise SyfisError("--wandb needs the wandb package: pip install wandb (then wandb login)") from None
    return wandb


def _scalars(values: Mapping[str, object]) -> dict[str, float]:
    """The finite numbers of a log record (strings, lists and NaN stay in log.jsonl only)."""
    out = {}
    for key, value in values.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            continue
        if math.isfinite(value):
            out[key] = float(value)
    return out


class Tracker:
    """Scalars to TensorBoard (always, when the tensorboard package imports) and to wandb (``wandb``).

    ``start_step`` > 0 is a resumed run: TensorBoard drops the events a stopped run logged after its
    last checkpoint (``purge_step``), and wandb continues the run whose id the folder holds.
    """

    def __init__(self, out_dir: str | Path, *, enabled: bool = True, wandb: bool = False,
                 config: Mapping | None = None, start_step: int = 0, job: str = "syfis",
                 warn=print) -> None:
        self.out_dir = Path(out_dir)
        self._tb = None
        self._wandb = None
        self._last: dict[str, tuple[float, int]] = {}  # group -> (time, step) of its previous log
        self._start = (time.perf_counter(), start_step)
        if not enabled:
            return
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:  # torch imports tensorboard lazily; a missing package only loses the events
            warn("TensorBoard event files are not written: pip install tensorboard")
        else:
            self._tb = SummaryWriter(str(self.out_dir), purge_step=start_step or None)
        if wandb:
            self._wandb = self._start_wandb(dict(config or {}), job, resume=start_step > 0)
        atexit.register(self.close)  # a run stopped by a signal or an error still flushes its events

    def _start_wandb(self, config: dict, job: str, resume: bool):
        wandb = require_wandb()
        id_file = self.out_dir / WANDB_ID_FILE
        run_id = id_file.read_text().strip() if resume and id_file.is_file() else None
        if run_id is None:
            run_id = wandb.util.generate_id()
            id_file.write_text(run_id + "\n", encoding="utf-8")
        return wandb.init(project=os.environ.get("WANDB_PROJECT", "syfis"), name=self.out_dir.name,
                          id=run_id, resume="allow", job_type=job, config=config, dir=str(self.out_dir))

    def log(self, group: str, step: int, values: Mapping[str, object], rate: str | None = None) -> None:
        """Every finite number of ``values`` as ``group/name`` at ``step``; with ``rate`` ("iterations"),
        also ``group/<rate>_per_s``: steps per second since this group's previous log (or the start)."""
        values = dict(values)
        now = time.perf_counter()
        if rate is not None:
            then, before = self._last.get(group, self._start)
            if now > then and step > before:
                values[f"{rate}_per_s"] = (step - before) / (now - then)
        self._last[group] = (now, step)
        scalars = {f"{group}/{k}": v for k, v in _scalars(values).items()}
        if not scalars:
            return
        if self._tb is not None:
            for tag, value in scalars.items():
                self._tb.add_scalar(tag, value, step)
        if self._wandb is not None:
            self._wandb.log(scalars, step=step)

    def flush(self) -> None:
        if self._tb is not None:
            self._tb.flush()

    def close(self) -> None:
        """Flush and close; later calls (and :meth:`log`) do nothing."""
        if self._tb is not None:
            self._tb.close()
            self._tb = None
        if self._wandb is not None:
            self._wandb.finish()
            self._wandb = None

    def __enter__(self) -> Tracker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
