"""One process or DDP under torchrun, and the device a process trains on."""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch

from predictor.engine.errors import TrainingError


@dataclass(frozen=True)
class DistInfo:
    """This process's place in a (possibly single-process) run."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def init_distributed() -> DistInfo:
    """DDP when launched by torchrun (WORLD_SIZE > 1 in the environment), else one process."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistInfo()
    import torch.distributed as dist

    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if torch.cuda.is_available():
        torch.cuda.set_device(local_rank)  # before NCCL init: one GPU per process
    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if torch.cuda.is_available() else "gloo")
    return DistInfo(rank=dist.get_rank(), world_size=dist.get_world_size(), local_rank=local_rank)


def resolve_device(name: str, dist_info: DistInfo | None = None) -> torch.device:
    """``auto`` -> CUDA (this rank's GPU) when available, else CPU.

    Raises:
        TrainingError: ``cuda`` asked for where CUDA is not available.
    """
    if name == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda", dist_info.local_rank if dist_info else 0)
        return torch.device("cpu")
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise TrainingError(
            f"device {name!r} requested but CUDA is not available; use --device cpu"
        )
    return device
