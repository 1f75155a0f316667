"""Every metric of CONVENTIONS.md §6 for one evaluation run, per future step and in the mean.

:class:`MetricSuite` takes numpy batches of the model's probabilities (semantic grids
Y_hat, warped grids W, present grid Y_hat_t, flows) and of the ground truth, accumulates
IoU, PR-AUC (streaming and per-batch mean), soft IoU, EPE, flow-grounded occupancy and
vehicle retention, and returns one nested dict (JSON-serialisable, NaN where a metric is
undefined). Future steps are keyed ``"t+1"``..``"t+P"``; ``"mean"`` is the plain mean of
the per-step values over t+1..t+P; the present step t is reported on its own and never
enters the mean (FIERY's IoU includes it).

Moving vehicles (``"moving"``, when ``instance`` and ``instance_dynamic`` are given): the
same metrics restricted to the vehicles dynamic in the window, beside the all-vehicle ones
(:mod:`predictor.metrics.moving` defines them).

Typical use with a ``WindowBatch`` ``batch`` and the model's output ``out``::

    suite = MetricSuite(MetricSuiteConfig(two_wheelers_as_vehicles=False))
    suite.update(
        target_vehicle=batch.vehicle.numpy(),                      # (B, 5, H, W)
        pred_present=out.present_probs[:, 0].numpy(),              # (B, H, W)
        pred_semantic=torch.sigmoid(out.future_logits[:, :, 0]).numpy(),
        pred_warped=out.warped[:, :, 0].numpy(),                   # (B, 4, H, W)
        pred_flow_cells=flow_normalised_to_cells(out.flow).numpy(),  # (B, 4, 2, H, W)
        target_flow_cells=batch.flow.numpy(),
        flow_valid=batch.flow_valid.numpy(),
        instance=batch.instance.numpy(),
        instance_dynamic=batch.instance_dynamic.numpy(),
    )
    print(results_markdown(suite.compute()))
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from data_schemas import v1
from predictor.errors import ConfigError
from predictor.metrics.accumulators import EPEAccumulator, FlowGroundedAccumulator
from predictor.metrics.binary import pr_thresholds
from predictor.metrics.grids import GRID_KINDS, GridMetrics, grid_results, step_keys, step_sequence
from predictor.metrics.inputs import MetricInputError
from predictor.metrics.moving import MovingMetrics
from predictor.metrics.retention import RetentionAccumulator, dynamic_and_static_cells


@dataclass(frozen=True, kw_only=True)
class MetricSuiteConfig:
    """Settings of an evaluation; written into the results under ``"settings"``.

    Attributes:
        num_future_steps: P, future keyframes t+1..t+P (the paper: 4).
        step_s: seconds between keyframes (nuScenes keyframes: 0.5 s).
        iou_threshold: a cell is predicted positive for IoU when ``pred > iou_threshold``.
        num_thresholds: PR-AUC thresholds, as ``keras.metrics.AUC(num_thresholds=...)``.
        soft_iou_target_threshold: soft IoU target ``g = target >= this``; None uses the
            raw coverage as a soft target (Waymo's literal form).
        resolution_m: grid cell size in metres, for EPE in metres.
        retention_min_cells: footprint / overlap size in cells of the retention metric.
        retention_prob_threshold: overlap cells need ``pred > this``.
        two_wheelers_as_vehicles: whether the ground truth counted bicycles and motorcycles
            as vehicles (CONVENTIONS.md §4: stated in every results table).
    """

    num_future_steps: int = v1.FUTURE_FRAMES
    step_s: float = v1.KEYFRAME_PERIOD_US * 1e-6
    iou_threshold: float = 0.5
    num_thresholds: int = 100
    soft_iou_target_threshold: float | None = v1.POSITIVE_COVERAGE
    resolution_m: float = v1.GRID_RESOLUTION_M
    retention_min_cells: int = 10
    retention_prob_threshold: float = 0.3
    two_wheelers_as_vehicles: bool = False

    def __post_init__(self) -> None:
        if self.num_future_steps < 1:
            raise ConfigError(f"num_future_steps must be >= 1, got {self.num_future_steps}")
        if not self.step_s > 0:
            raise ConfigError(f"step_s must be > 0, got {self.step_s}")
        if not 0.0 <= self.iou_threshold <= 1.0:
            raise ConfigError(f"iou_threshold must be in [0, 1], got {self.iou_threshold}")
        if self.num_thresholds < 3:
            raise ConfigError(f"num_thresholds must be >= 3, got {self.num_thresholds}")
        if self.soft_iou_target_threshold is not None and not (
            0.0 < self.soft_iou_target_threshold <= 1.0
        ):
            raise ConfigError(
                "soft_iou_target_threshold must be in (0, 1] or None, got "
                f"{self.soft_iou_target_threshold}"
            )
        if not self.resolution_m > 0:
            raise ConfigError(f"resolution_m must be > 0, got {self.resolution_m}")
        if self.retention_min_cells < 1:
            raise ConfigError(f"retention_min_cells must be >= 1, got {self.retention_min_cells}")
        if not 0.0 <= self.retention_prob_threshold < 1.0:
            raise ConfigError(
                f"retention_prob_threshold must be in [0, 1), got {self.retention_prob_threshold}"
            )


class MetricSuite:
    """Accumulates every metric of an evaluation run; mergeable across workers.

    Call :meth:`update` once per batch with what the model produced (any of the optional
    predictions may be None: semantics-only runs have no warped grids or flows, flow-only
    runs no semantic future grids), then :meth:`compute`.
    """

    def __init__(self, config: MetricSuiteConfig | None = None) -> None:
        self.config = MetricSuiteConfig() if config is None else config
        p = self.config.num_future_steps
        self.present = GridMetrics(self.config, 1)
        self.grids = {kind: GridMetrics(self.config, p) for kind in GRID_KINDS}
        self.epe = [EPEAccumulator(self.config.resolution_m) for _ in range(p)]
        self.flow_grounded = [
            FlowGroundedAccumulator(
                self.config.num_thresholds, self.config.soft_iou_target_threshold
            )
            for _ in range(p)
        ]
        self.retention = {
            kind: RetentionAccumulator(
                self.config.retention_min_cells, self.config.retention_prob_threshold
            )
            for kind in GRID_KINDS
        }
        self.moving = MovingMetrics(self.config)
        self.num_windows = 0
        self.seen: set[str] = set()
        self.flow_grounded_source: str | None = None

    def update(
        self,
        *,
        target_vehicle: np.ndarray,
        pred_present: np.ndarray | None = None,
        pred_semantic: np.ndarray | None = None,
        pred_warped: np.ndarray | None = None,
        pred_flow_cells: np.ndarray | None = None,
        target_flow_cells: np.ndarray | None = None,
        flow_valid: np.ndarray | None = None,
        warped_origin_occupancy: np.ndarray | None = None,
        instance: np.ndarray | None = None,
        instance_dynamic: np.ndarray | None = None,
    ) -> None:
        """Add one batch of B windows. All arrays numpy, probabilities in [0, 1].

        Args:
            target_vehicle: (B, P + 1, H, W) GT box coverage of t..t+P (>= 0.5 positive).
            pred_present: (B, H, W) Y_hat_t.
            pred_semantic: (B, P, H, W) Y_hat_{t+1..t+P}.
            pred_warped: (B, P, H, W) W_{t+1..t+P}.
            pred_flow_cells: (B, P, 2, H, W) predicted backward flow, cells, (col, row).
            target_flow_cells: (B, P, 2, H, W) GT backward flow, cells, (col, row).
            flow_valid: (B, P, H, W) bool, where the GT flow is defined.
            warped_origin_occupancy: (B, P, H, W) GT coverage of t+k-1 warped by the
                predicted flow of t+k (``backward_warp`` of ``target_vehicle[:, :P]``);
                computed here on the CPU from ``target_vehicle`` and ``pred_flow_cells``
                when None. Pass it when the warp already ran on a GPU.
            instance: (B, P + 1, H, W) int GT instance ids of t..t+P on the positive
                cells, 0 = none.
            instance_dynamic: (B, K) bool per instance id. With ``instance``, enables the
                vehicle retention and the moving-vehicle metrics.
        """
        p = self.config.num_future_steps
        target = np.asarray(target_vehicle)
        if target.ndim != 4 or target.shape[1] != p + 1:
            raise MetricInputError(
                f"target_vehicle must be (B, P + 1, H, W) with P = {p}, got shape {target.shape}"
            )
        b, _, h, w = target.shape
        future_shape = (b, p, h, w)
        for name, arr in (("pred_semantic", pred_semantic), ("pred_warped", pred_warped)):
            if arr is not None and np.shape(arr) != future_shape:
                raise MetricInputError(f"{name} must be {future_shape}, got {np.shape(arr)}")
        if pred_present is not None:
            if np.shape(pred_present) != (b, h, w):
                raise MetricInputError(
                    f"pred_present must be {(b, h, w)}, got {np.shape(pred_present)}"
                )
        cells = None
        if instance is not None and instance_dynamic is not None:
            if np.shape(instance) != target.shape:
                raise MetricInputError(
                    f"instance must be {target.shape} like target_vehicle, got {np.shape(instance)}"
                )
            cells = dynamic_and_static_cells(instance, instance_dynamic)
        if pred_present is not None:
            self.present.update(0, pred_present, target[:, 0])
            self.seen.add("present")
        for kind, arr in (("semantic", pred_semantic), ("warped", pred_warped)):
            if arr is None:
                continue
            for k in range(p):
                self.grids[kind].update(k, arr[:, k], target[:, k + 1])
            self.seen.add(kind)
            if instance is not None and instance_dynamic is not None:
                self.retention[kind].update(arr, instance, instance_dynamic)
                self.seen.add(f"retention_{kind}")
        if pred_flow_cells is not None:
            self._update_flow(
                target,
                pred_semantic,
                pred_warped,
                pred_flow_cells,
                target_flow_cells,
                flow_valid,
                warped_origin_occupancy,
            )
        if cells is not None:
            self.moving.update(
                target=target,
                dynamic=cells[0],
                static=cells[1],
                preds={"present": pred_present, "semantic": pred_semantic, "warped": pred_warped},
                pred_flow_cells=pred_flow_cells,
                target_flow_cells=target_flow_cells,
                flow_valid=flow_valid,
            )
        self.num_windows += b

    def _update_flow(
        self,
        target: np.ndarray,
        pred_semantic: np.ndarray | None,
        pred_warped: np.ndarray | None,
        pred_flow_cells: np.ndarray,
        target_flow_cells: np.ndarray | None,
        flow_valid: np.ndarray | None,
        warped_origin_occupancy: np.ndarray | None,
    ) -> None:
        b, _, h, w = target.shape
        p = self.config.num_future_steps
        if np.shape(pred_flow_cells) != (b, p, 2, h, w):
            raise MetricInputError(
                f"pred_flow_cells must be {(b, p, 2, h, w)}, got {np.shape(pred_flow_cells)}"
            )
        if target_flow_cells is not None:
            for k in range(p):
                valid = None if flow_valid is None else np.asarray(flow_valid)[:, k]
                self.epe[k].update(pred_flow_cells[:, k], target_flow_cells[:, k], valid)
            self.seen.add("epe")
        occupancy = pred_semantic if pred_semantic is not None else pred_warped
        if occupancy is None:
            return
        source = "semantic" if pred_semantic is not None else "warped"
        if self.flow_grounded_source not in (None, source):
            raise MetricInputError(
                f"flow-grounded occupancy came from {self.flow_grounded_source} grids before "
                f"and from {source} grids now; feed one kind of run to one suite"
            )
        self.flow_grounded_source = source
        if warped_origin_occupancy is None:
            warped_origin_occupancy = _warp_origins(target, np.asarray(pred_flow_cells))
        elif np.shape(warped_origin_occupancy) != (b, p, h, w):
            raise MetricInputError(
                f"warped_origin_occupancy must be {(b, p, h, w)}, got "
                f"{np.shape(warped_origin_occupancy)}"
            )
        for k in range(p):
            self.flow_grounded[k].update(
                pred_occupancy=occupancy[:, k],
                warped_origin_occupancy=warped_origin_occupancy[:, k],
                target_occupancy=target[:, k + 1],
            )
        self.seen.add("flow_grounded")

    def merge(self, other: MetricSuite) -> MetricSuite:
        """Add another worker's suite (same config) into this one; returns self."""
        if other.config != self.config:
            raise MetricInputError("cannot merge metric suites with different configs")
        if None not in (self.flow_grounded_source, other.flow_grounded_source) and (
            self.flow_grounded_source != other.flow_grounded_source
        ):
            raise MetricInputError("cannot merge suites whose flow-grounded sources differ")
        self.present.merge(other.present)
        for kind in GRID_KINDS:
            self.grids[kind].merge(other.grids[kind])
            self.retention[kind].merge(other.retention[kind])
        self.moving.merge(other.moving)
        for mine, theirs in zip(self.epe, other.epe, strict=True):
            mine.merge(theirs)
        for fg_mine, fg_theirs in zip(self.flow_grounded, other.flow_grounded, strict=True):
            fg_mine.merge(fg_theirs)
        self.num_windows += other.num_windows
        self.seen |= other.seen
        self.flow_grounded_source = self.flow_grounded_source or other.flow_grounded_source
        return self

    def compute(self) -> dict[str, Any]:
        """The nested results dict; sections never fed are None.

        Keys: ``settings`` (the config), ``num_windows``, ``present`` (iou, pr_auc,
        pr_auc_batch_mean, soft_iou, soft_iou_batch_mean of Y_hat_t), ``semantic`` and
        ``warped`` (``{"steps": {"t+1": {...}, ...}, "mean": {...}}`` of the same five),
        ``epe`` (per step and mean: epe_cells, epe_m, epe_moving_cells, epe_moving_m,
        num_cells, num_moving_cells), ``flow_grounded`` (``source`` plus per step and mean:
        pr_auc, pr_auc_batch_mean, soft_iou, soft_iou_batch_mean), ``retention``
        (``{"semantic": ..., "warped": ...}``, each dynamic / static counts), ``moving``
        (the moving-vehicle metrics of :mod:`predictor.metrics.moving`: ``present``, ``semantic``,
        ``warped`` and ``epe`` laid out as the sections of those names, each None when not
        fed, and ``num_dynamic_cells``; None without ``instance``), ``pr_curves``
        (the streaming PR counts behind the AUCs, for PR curves: ``thresholds`` and, for
        ``present`` and per step of ``semantic`` / ``warped``, ``{"tp", "fp", "fn"}`` lists
        with one count per threshold; ``tp[i]`` counts the positives with
        ``pred > thresholds[i]``).
        """
        p = self.config.num_future_steps
        results: dict[str, Any] = {
            "settings": dataclasses.asdict(self.config),
            "num_windows": self.num_windows,
            **grid_results(self.present, self.grids, self.epe, self.seen, p),
        }
        if "flow_grounded" in self.seen:
            results["flow_grounded"] = {
                "source": self.flow_grounded_source,
                **step_sequence([acc.compute() for acc in self.flow_grounded], p),
            }
        else:
            results["flow_grounded"] = None
        retention = {
            kind: self.retention[kind].compute()
            for kind in GRID_KINDS
            if f"retention_{kind}" in self.seen
        }
        results["retention"] = retention or None
        results["moving"] = self.moving.compute()
        results["pr_curves"] = self._pr_curves()
        return results

    def _pr_curves(self) -> dict[str, Any]:
        p = self.config.num_future_steps
        curves: dict[str, Any] = {
            "thresholds": pr_thresholds(self.config.num_thresholds).astype(float).tolist(),
            "present": self.present.step_curve(0) if "present" in self.seen else None,
        }
        for kind in GRID_KINDS:
            curves[kind] = (
                {key: self.grids[kind].step_curve(k) for k, key in enumerate(step_keys(p))}
                if kind in self.seen
                else None
            )
        return curves


def _warp_origins(target: np.ndarray, pred_flow_cells: np.ndarray) -> np.ndarray:
    """(B, P, H, W): GT coverage of t+k-1 warped by the predicted flow of t+k.

    Uses :func:`predictor.warp.backward_warp` in float64 on the CPU (faster than the numpy
    twin and equal to it to float64 rounding, docs/predictor.md; torch is imported only here).
    """
    import torch

    from predictor.warp import backward_warp, flow_cells_to_normalised

    b, steps_plus_one, h, w = target.shape
    p = steps_plus_one - 1
    src = torch.from_numpy(np.ascontiguousarray(target[:, :p], dtype=np.float64))
    flow = torch.from_numpy(np.ascontiguousarray(pred_flow_cells, dtype=np.float64))
    with torch.no_grad():
        warped = backward_warp(
            src.reshape(b * p, 1, h, w), flow_cells_to_normalised(flow.reshape(b * p, 2, h, w))
        )
    # Bilinear weights sum to at most 1, but float rounding may step just outside [0, 1].
    return np.clip(warped.reshape(b, p, h, w).numpy(), 0.0, 1.0)
