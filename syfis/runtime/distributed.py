"""DDP plumbing shared by the training loops: one process per rank, started by ``torchrun``.

``WORLD_SIZE`` unset or 1 means a plain single-process run: nothing is initialised and every helper
here is a no-op.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch

from syfis.runtime.checkpointing import rng_state


@dataclass(frozen=True)
class Dist:
    rank: int = 0
    world: int = 1

    @property
    def main(self) -> bool:
        """Rank 0 evaluates, logs and writes checkpoints."""
        return self.rank == 0


def init_distributed(device_type: str | None = None) -> Dist:
    """Join the process group torchrun describes (nccl on GPUs, gloo on CPUs; ``device_type`` "cpu"
    picks gloo on a machine with GPUs too, for ``--device cpu``)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Dist()
    import torch.distributed as tdist

    if not tdist.is_initialized():
        gpu = torch.cuda.is_available() and device_type != "cpu"
        tdist.init_process_group("nccl" if gpu else "gloo")
    return Dist(tdist.get_rank(), tdist.get_world_size())


def gather_rng_states(dist: Dist) -> list[dict]:
    """Every rank's RNG states, in rank order (a collective: every rank must call it)."""
    state = rng_state()
    if dist.world == 1:
        return [state]
    import torch.distributed as tdist

    states: list = [None] * dist.world
    tdist.all_gather_object(states, state)
    return states


def barrier(dist: Dist) -> None:
    if dist.world > 1:
        import torch.distributed as tdist

        tdist.barrier()


def cleanup() -> None:
    """Leave the process group, if one was joined."""
    import torch.distributed as tdist

    if tdist.is_available() and tdist.is_initialized():
        tdist.destroy_process_group()
