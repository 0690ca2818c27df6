"""Rank / world size under ``torchrun``, with gloo on CPU and NCCL on CUDA (docs/design.md §9)."""

from __future__ import annotations

import os
from dataclasses import dataclass


@dataclass(frozen=True)
class DistContext:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    def barrier(self) -> None:
        if self.world_size > 1:
            import torch.distributed as dist

            dist.barrier()

    def gather(self, obj: object) -> list[object]:
        """Every rank's ``obj``, in rank order (the object itself when single-process)."""
        if self.world_size == 1:
            return [obj]
        import torch.distributed as dist

        out: list[object] = [None] * self.world_size
        dist.all_gather_object(out, obj)
        return out


def dist_context(device: str = "cpu") -> DistContext:
    """The process group of this run, joined from torchrun's environment when not yet initialised."""
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    if world_size <= 1:
        return DistContext()
    import torch
    import torch.distributed as dist

    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if not dist.is_initialized():
        use_nccl = device.startswith("cuda") and torch.cuda.is_available()
        if use_nccl:
            torch.cuda.set_device(local_rank)
        dist.init_process_group(backend="nccl" if use_nccl else "gloo")
    return DistContext(dist.get_rank(), dist.get_world_size(), local_rank)


def rank_slice(items: list, batch_size: int, ctx: DistContext) -> list:
    """The batches of ``items`` this rank takes: batch b goes to rank b mod world_size.

    Slicing whole batches keeps every batch the same as in a single-process run, so the results are
    identical too.
    """
    if ctx.world_size == 1:
        return list(items)
    out: list = []
    for b, start in enumerate(range(0, len(items), batch_size)):
        if b % ctx.world_size == ctx.rank:
            out.extend(items[start:start + batch_size])
    return out
