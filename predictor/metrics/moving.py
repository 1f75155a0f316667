"""Metrics of the moving vehicles, the ``"moving"`` section of
:class:`~predictor.metrics.MetricSuite` results, beside the all-vehicle ones.

Copy-present scores well on every vehicle because most of them are parked; these numbers
ask whether the vehicles that move are predicted where they go. A vehicle instance is
dynamic when its mean GT speed over the horizon is >= 0.5 m/s (CONVENTIONS.md §6). From
``instance`` (B, P + 1, H, W), the GT ids on the positive cells of t..t+P (0 = none), and
``instance_dynamic`` (B, K) bool per id::

    dyn[b, s]  = instance_dynamic[b][instance[b, s]]      (id 0: False)
    stat[b, s] = (instance[b, s] != 0) & ~dyn[b, s]

- Moving target at step s: ``target_vehicle[:, s] * dyn[:, s]``, the coverage of the
  dynamic instances' cells only.
- Scored cells at step s: every cell except those of static instances, ``~stat[:, s]``.
  A parked car predicted or not changes nothing; a moving car left at its old place (as
  copy-present leaves it) counts as false positives there and its new footprint as misses.
- IoU, PR-AUC (streaming and per-batch mean) and soft IoU of the present grid Y_hat_t
  (against step 0) and of the semantic and warped grids (steps 1..P), per step and as the
  mean over t+1..t+P, with the accumulators' ``valid`` mask; their conventions hold, so
  without a dynamic instance the IoU is NaN (unless something is predicted off the static
  cars: then 0) and the PR-AUC 0.
- EPE over ``flow_valid & dyn[:, 1:]``, the valid GT flow cells of dynamic instances (its
  ``epe_moving_*`` entries keep the non-zero GT flow subset of those).
- ``num_dynamic_cells``: positive cells of dynamic instances summed over t+1..t+P.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from predictor.metrics.accumulators import EPEAccumulator
from predictor.metrics.grids import GRID_KINDS, GridMetrics, grid_results
from predictor.metrics.inputs import positives

if TYPE_CHECKING:
    from predictor.metrics.suite import MetricSuiteConfig


class MovingMetrics:
    """IoU, PR-AUC and soft IoU of the present, semantic and warped grids, and the EPE, of the
    moving vehicles only (the module docstring); mergeable across workers."""

    def __init__(self, config: MetricSuiteConfig) -> None:
        p = config.num_future_steps
        self.num_steps = p
        self.present = GridMetrics(config, 1)
        self.grids = {kind: GridMetrics(config, p) for kind in GRID_KINDS}
        self.epe = [EPEAccumulator(config.resolution_m) for _ in range(p)]
        self.num_dynamic_cells = 0
        self.seen: set[str] = set()

    def update(
        self,
        *,
        target: np.ndarray,
        dynamic: np.ndarray,
        static: np.ndarray,
        preds: dict[str, np.ndarray | None],
        pred_flow_cells: np.ndarray | None,
        target_flow_cells: np.ndarray | None,
        flow_valid: np.ndarray | None,
    ) -> None:
        """Add one batch.

        Args:
            target: (B, P + 1, H, W) GT coverage of t..t+P.
            dynamic: (B, P + 1, H, W) bool, cells of dynamic instances.
            static: (B, P + 1, H, W) bool, cells of static instances (not scored).
            preds: ``"present"`` (B, H, W), ``"semantic"`` and ``"warped"`` (B, P, H, W)
                probabilities, or None where the model has no such output.
            pred_flow_cells: (B, P, 2, H, W) predicted backward flow, cells, (col, row).
            target_flow_cells: (B, P, 2, H, W) GT backward flow, cells, (col, row).
            flow_valid: (B, P, H, W) bool, where the GT flow is defined.
        """
        moving_target = target * dynamic
        scored = ~static
        self.num_dynamic_cells += int(np.count_nonzero(positives(target[:, 1:]) & dynamic[:, 1:]))
        self.seen.add("fed")
        pred_present = preds.get("present")
        if pred_present is not None:
            self.present.update(0, pred_present, moving_target[:, 0], scored[:, 0])
            self.seen.add("present")
        for kind in GRID_KINDS:
            arr = preds.get(kind)
            if arr is None:
                continue
            for k in range(self.num_steps):
                self.grids[kind].update(k, arr[:, k], moving_target[:, k + 1], scored[:, k + 1])
            self.seen.add(kind)
        if pred_flow_cells is not None and target_flow_cells is not None:
            valid = dynamic[:, 1:]
            if flow_valid is not None:
                valid = valid & np.asarray(flow_valid)
            for k, acc in enumerate(self.epe):
                acc.update(pred_flow_cells[:, k], target_flow_cells[:, k], valid[:, k])
            self.seen.add("epe")

    def merge(self, other: MovingMetrics) -> None:
        """Add another worker's counts (same config) into these."""
        self.present.merge(other.present)
        for kind in GRID_KINDS:
            self.grids[kind].merge(other.grids[kind])
        for mine, theirs in zip(self.epe, other.epe, strict=True):
            mine.merge(theirs)
        self.num_dynamic_cells += other.num_dynamic_cells
        self.seen |= other.seen

    def compute(self) -> dict[str, Any] | None:
        """``present``, ``semantic``, ``warped``, ``epe`` (each None when not fed) and
        ``num_dynamic_cells``; None when no instances were ever given."""
        if "fed" not in self.seen:
            return None
        results = grid_results(self.present, self.grids, self.epe, self.seen, self.num_steps)
        results["num_dynamic_cells"] = self.num_dynamic_cells
        return results
