"""Vehicle IoU the LSS way: a cell is predicted when its logit is > 0, intersection and union
are summed over the whole split; also by distance band from the ego."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from dogm_pipeline.semantics.camera.config import BevConfig

#: Distance bands of the report, metres from the ego origin to the cell centre.
DISTANCE_BANDS_M: tuple[tuple[float, float], ...] = ((0.0, 20.0), (20.0, 35.0), (35.0, 50.0))


def band_masks(bev: BevConfig) -> torch.Tensor:
    """(1 + K, cells, cells) bool: every cell, then each distance band [lo, hi)."""
    centres = bev.grid.cell_centers_local()
    dist = torch.from_numpy(np.hypot(centres[..., 0], centres[..., 1]))
    masks = [torch.ones_like(dist, dtype=torch.bool)]
    masks += [(dist >= lo) & (dist < hi) for lo, hi in DISTANCE_BANDS_M]
    return torch.stack(masks)


def band_name(lo: float, hi: float) -> str:
    return f"{lo:g}-{hi:g} m"


class IouCounter:
    """Streaming intersection and union over a split, for all cells and per band."""

    def __init__(self, bev: BevConfig):
        self.masks = band_masks(bev)
        self.intersection = torch.zeros(len(self.masks), dtype=torch.float64)
        self.union = torch.zeros(len(self.masks), dtype=torch.float64)
        self.keyframes = 0

    def add(self, logits: torch.Tensor, target: torch.Tensor) -> None:
        """Count a batch: logits and target (B, 1, cells, cells)."""
        pred = (logits.detach().float() > 0).cpu()[:, 0]
        true = (target.detach() > 0.5).cpu()[:, 0]
        m = self.masks[:, None]
        self.intersection += (pred & true)[None].logical_and(m).flatten(1).sum(1).double()
        self.union += (pred | true)[None].logical_and(m).flatten(1).sum(1).double()
        self.keyframes += int(logits.shape[0])

    @staticmethod
    def batch_iou(logits: torch.Tensor, target: torch.Tensor) -> float:
        """IoU of one batch (0 when it has neither predictions nor positives)."""
        pred, true = logits.detach() > 0, target.detach() > 0.5
        union = float((pred | true).sum())
        return float((pred & true).sum()) / union if union else 0.0

    @staticmethod
    def _ratio(i: float, u: float) -> float | None:
        return i / u if u > 0 else None

    def result(self) -> dict[str, Any]:
        """``iou`` (None without any positive), ``bands`` {name: iou}, raw counts."""
        i, u = self.intersection.tolist(), self.union.tolist()
        return {
            "iou": self._ratio(i[0], u[0]),
            "bands": {
                band_name(lo, hi): self._ratio(i[k + 1], u[k + 1])
                for k, (lo, hi) in enumerate(DISTANCE_BANDS_M)
            },
            "intersection": i[0],
            "union": u[0],
            "keyframes": self.keyframes,
        }
