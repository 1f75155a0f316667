"""Vehicle retention, the paper's Table II (CONVENTIONS.md §6).

Every GT vehicle instance present at t is followed through t+1..t+P. At a step where its
GT footprint has at least ``min_cells`` cells inside the grid, it is *lost* when fewer than
``min_cells`` of those footprint cells have a prediction above ``prob_threshold`` (the
paper: 10 cells, 0.625 m^2, probability > 0.3). It is *retained* when it is never lost.
Steps where the footprint is smaller (a vehicle leaving the grid, or a small one) do not
judge it; an instance never judged at any step counts as retained and is also counted
apart as ``never_judged``. Dynamic instances (mean GT speed over the horizon >= 0.5 m/s)
and static ones are counted separately.

:func:`check_instances` and :func:`dynamic_and_static_cells` (which cells belong to dynamic
and to static instances) are shared with the moving-vehicle metrics of
:class:`~predictor.metrics.MetricSuite`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from predictor.metrics.inputs import MetricInputError, as_probabilities

_GROUPS = ("dynamic", "static")


def check_instances(instance: np.ndarray, instance_dynamic: np.ndarray) -> None:
    """Check that GT instance ids and their dynamic flags go together.

    Args:
        instance: (*lead, S, H, W) integer GT instance ids, 0 = no vehicle; ``lead`` is
            () for one window, (B,) for a batch.
        instance_dynamic: (*lead, K) bool indexed by instance id (K > every id present).

    Raises:
        MetricInputError: ids are not integers or negative, flags are not bool, the
            leading shapes differ, or an id has no flag.
    """
    lead = instance.shape[:-3]
    if instance.ndim < 3:
        raise MetricInputError(f"instance must be (..., S, H, W), got shape {instance.shape}")
    if not np.issubdtype(instance.dtype, np.integer):
        raise MetricInputError(f"instance must hold integer ids, got dtype {instance.dtype}")
    want = "(K,)" if not lead else f"({', '.join(map(str, lead))}, K)"
    if (
        instance_dynamic.ndim != len(lead) + 1
        or instance_dynamic.shape[:-1] != lead
        or instance_dynamic.dtype != np.bool_
    ):
        raise MetricInputError(
            f"instance_dynamic must be a {want} bool array, got {instance_dynamic.dtype} "
            f"{instance_dynamic.shape}"
        )
    if instance.size and instance.min() < 0:
        raise MetricInputError("instance ids must be >= 0 (0 = no vehicle)")
    num_ids = instance_dynamic.shape[-1]
    if instance.size and instance.max() >= num_ids:
        raise MetricInputError(
            f"instance id {int(instance.max())} has no entry in instance_dynamic of length "
            f"{num_ids}"
        )


def dynamic_and_static_cells(
    instance: np.ndarray, instance_dynamic: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The cells of dynamic instances and those of static ones, step by step.

    Args:
        instance: (B, S, H, W) integer GT instance ids, 0 = no vehicle.
        instance_dynamic: (B, K) bool indexed by instance id (id 0 is never dynamic).

    Returns:
        ``(dynamic, static)``, both (B, S, H, W) bool: ``dynamic[b, s]`` where the cell's
        instance is dynamic in window b, ``static`` where it belongs to a static instance;
        cells without an instance are in neither.
    """
    inst = np.asarray(instance)
    flags = np.asarray(instance_dynamic)
    if inst.ndim != 4:
        raise MetricInputError(f"instance must be (B, S, H, W), got shape {inst.shape}")
    check_instances(inst, flags)
    b = inst.shape[0]
    ids = inst.reshape(b, -1).astype(np.intp, copy=False)
    occupied = inst != 0
    dynamic = np.take_along_axis(flags, ids, axis=1).reshape(inst.shape) & occupied
    return dynamic, occupied & ~dynamic


class RetentionAccumulator:
    """Counts of retained / followed vehicle instances, dynamic and static."""

    def __init__(self, min_cells: int = 10, prob_threshold: float = 0.3) -> None:
        if min_cells < 1:
            raise MetricInputError(f"min_cells must be >= 1, got {min_cells}")
        if not 0.0 <= prob_threshold < 1.0:
            raise MetricInputError(f"prob_threshold must be in [0, 1), got {prob_threshold}")
        self.min_cells = min_cells
        self.prob_threshold = prob_threshold
        self.total = {g: 0 for g in _GROUPS}
        self.retained = {g: 0 for g in _GROUPS}
        self.never_judged = {g: 0 for g in _GROUPS}
        # Lost instances per future step (first step at which each was lost).
        self.first_lost_at: dict[str, list[int]] = {g: [] for g in _GROUPS}

    def update_window(
        self, pred: np.ndarray, instance: np.ndarray, instance_dynamic: np.ndarray
    ) -> None:
        """Add one window.

        Args:
            pred: (P, H, W) float probabilities of t+1..t+P.
            instance: (P + 1, H, W) integer GT instance ids of t..t+P, 0 = no vehicle.
            instance_dynamic: (K,) bool indexed by instance id (K > every id present).
        """
        pred = as_probabilities("pred", pred)
        inst = np.asarray(instance)
        dynamic = np.asarray(instance_dynamic)
        if pred.ndim != 3:
            raise MetricInputError(f"pred must be (P, H, W), got shape {pred.shape}")
        steps = pred.shape[0]
        if inst.shape != (steps + 1, *pred.shape[1:]):
            raise MetricInputError(
                f"instance must be (P + 1, H, W) = {(steps + 1, *pred.shape[1:])} for t..t+P, "
                f"got shape {inst.shape}"
            )
        check_instances(inst, dynamic)
        num_ids = dynamic.shape[0]
        present = np.bincount(inst[0].ravel(), minlength=num_ids) > 0
        present[0] = False
        lost = np.zeros(num_ids, dtype=bool)
        judged = np.zeros(num_ids, dtype=bool)
        first_lost = np.zeros(num_ids, dtype=np.int64)
        for k in range(steps):
            ids = inst[k + 1].ravel()
            footprint = np.bincount(ids, minlength=num_ids)
            hit = np.bincount(
                ids, weights=(pred[k].ravel() > self.prob_threshold), minlength=num_ids
            )
            judged_now = footprint >= self.min_cells
            lost_now = judged_now & (hit < self.min_cells) & ~lost
            first_lost[lost_now] = k + 1
            lost |= lost_now
            judged |= judged_now
        for group, members in (("dynamic", present & dynamic), ("static", present & ~dynamic)):
            self.total[group] += int(members.sum())
            self.retained[group] += int((members & ~lost).sum())
            self.never_judged[group] += int((members & ~judged).sum())
            self.first_lost_at[group].extend(first_lost[members & lost].tolist())

    def update(self, pred: np.ndarray, instance: np.ndarray, instance_dynamic: np.ndarray) -> None:
        """Add a batch of windows: ``pred`` (B, P, H, W), ``instance`` (B, P + 1, H, W),
        ``instance_dynamic`` (B, K) bool (as in ``WindowBatch``)."""
        pred = np.asarray(pred)
        if pred.ndim != 4:
            raise MetricInputError(f"pred must be (B, P, H, W), got shape {pred.shape}")
        if len(instance) != pred.shape[0] or len(instance_dynamic) != pred.shape[0]:
            raise MetricInputError(
                "pred, instance and instance_dynamic must have the same batch size, got "
                f"{pred.shape[0]}, {len(instance)}, {len(instance_dynamic)}"
            )
        for b in range(pred.shape[0]):
            self.update_window(pred[b], instance[b], instance_dynamic[b])

    def merge(self, other: RetentionAccumulator) -> RetentionAccumulator:
        if not isinstance(other, RetentionAccumulator):
            raise MetricInputError(f"cannot merge {type(other).__name__} into retention")
        if (other.min_cells, other.prob_threshold) != (self.min_cells, self.prob_threshold):
            raise MetricInputError("cannot merge retention counts of different settings")
        for g in _GROUPS:
            self.total[g] += other.total[g]
            self.retained[g] += other.retained[g]
            self.never_judged[g] += other.never_judged[g]
            self.first_lost_at[g].extend(other.first_lost_at[g])
        return self

    def compute(self) -> dict[str, dict[str, Any]]:
        """Per group (``dynamic``, ``static``): ``retained``, ``total``, ``percent``
        (NaN when total is 0), ``never_judged`` and ``lost_at_step`` (a list, count of
        instances first lost at t+1..t+P, as far as the longest horizon seen)."""
        out: dict[str, dict[str, Any]] = {}
        for g in _GROUPS:
            total = self.total[g]
            lost_at = np.bincount(np.asarray(self.first_lost_at[g], dtype=np.int64))
            out[g] = {
                "retained": self.retained[g],
                "total": total,
                "percent": 100.0 * self.retained[g] / total if total else float("nan"),
                "never_judged": self.never_judged[g],
                "lost_at_step": lost_at[1:].tolist(),
            }
        return out
