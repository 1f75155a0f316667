"""The typed training batch that every predictor component consumes.

Grids are the 240 x 240 allo-centric output grid of CONVENTIONS.md §2; vector fields have
channel 0 along columns and channel 1 along rows.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch

from data_schemas import v1

#: Input channel names in the stored order (CONVENTIONS.md §3), as the schema declares them.
INPUT_CHANNELS: tuple[str, ...] = v1.INPUT_CHANNELS

#: The dtype of each field of a batch that the model and the losses consume.
BATCH_DTYPES: dict[str, torch.dtype] = {
    "inputs": torch.float32,
    "vehicle": torch.float32,
    "flow": torch.float32,
    "flow_valid": torch.bool,
    "instance": torch.int64,
    "instance_dynamic": torch.bool,
    "index": torch.int64,
}

#: The dtypes in which a loader may send a batch across processes and to the device: the
#: store's own float16 (so the conversion to float32 is exact) and the smallest integer that
#: holds every instance id (0 .. MAX_INSTANCES - 1).
COMPACT_DTYPES: dict[str, torch.dtype] = {
    **BATCH_DTYPES,
    "inputs": torch.float16,
    "vehicle": torch.float16,
    "flow": torch.float16,
    "instance": torch.uint8 if v1.MAX_INSTANCES <= 256 else torch.int16,
}


@dataclass
class WindowBatch:
    """A batch of B windows (3 input keyframes t-2..t, 5 targets t..t+4).

    Attributes:
        inputs: (B, 3, C, H, W) float32, the selected input channels (default all 6 of
            ``INPUT_CHANNELS``; velocities in m/s, grid axes (col, row)).
        vehicle: (B, 5, H, W) float32 in [0, 1], box coverage at t..t+4 (>= 0.5 is positive).
        flow: (B, 4, 2, H, W) float32, backward flow of t+1..t+4 in cells of the 240 grid,
            grid axes (col, row): centroid(t+k-1) - centroid(t+k).
        flow_valid: (B, 4, H, W) bool, where ``flow`` is defined.
        instance: (B, 5, H, W) int64 instance id per cell at t..t+4, 0 = no vehicle.
        instance_dynamic: (B, K) bool, indexed by instance id: dynamic (mean GT speed over
            the horizon >= 0.5 m/s).
        index: (B,) int64, window indices in the store.
    """

    inputs: torch.Tensor
    vehicle: torch.Tensor
    flow: torch.Tensor
    flow_valid: torch.Tensor
    instance: torch.Tensor
    instance_dynamic: torch.Tensor
    index: torch.Tensor

    def to(self, device: torch.device | str, *, non_blocking: bool = False) -> WindowBatch:
        """The same batch with every tensor on ``device`` in the dtypes documented above: a
        compact batch (:data:`COMPACT_DTYPES`, as a loader sends it) is converted after the
        move, on the device, exactly (every stored value is representable in both)."""
        return WindowBatch(
            **{
                f.name: getattr(self, f.name)
                .to(device, non_blocking=non_blocking)
                .to(BATCH_DTYPES[f.name])
                for f in fields(self)
            }
        )

    def pin_memory(self) -> WindowBatch:
        """The same batch in page-locked memory (the DataLoader calls this when it pins)."""
        return WindowBatch(**{f.name: getattr(self, f.name).pin_memory() for f in fields(self)})

    @property
    def nbytes(self) -> int:
        """Bytes of all its tensors (what a DataLoader worker sends per batch)."""
        return sum(
            t.numel() * t.element_size() for t in (getattr(self, f.name) for f in fields(self))
        )
