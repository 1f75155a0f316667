"""The data order of a run: a pure function of (seed, epoch, rank)."""

from __future__ import annotations

import math

import torch


def epoch_batches(
    num_samples: int, batch_size: int, seed: int, epoch: int, rank: int = 0, world_size: int = 1
) -> list[list[int]]:
    """The batches of sample indices of one epoch for one rank (a function of its args).

    Every rank gets ``ceil(num_samples / world_size)`` indices (wrapping around, as
    DistributedSampler does), so all ranks run the same number of steps.
    """
    gen = torch.Generator().manual_seed(seed * 1_000_003 + epoch)
    perm = torch.randperm(num_samples, generator=gen).tolist()
    per_rank = math.ceil(num_samples / world_size)
    padded = (perm * math.ceil(per_rank * world_size / num_samples + 1))[: per_rank * world_size]
    mine = padded[rank::world_size]
    return [mine[i : i + batch_size] for i in range(0, len(mine), batch_size)]
