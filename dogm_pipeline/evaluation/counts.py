"""Pooled counts of the filter evaluation over scenes, and the report they give.

Definitions (vehicles whose centre lies in the grid and that the keyframe's sweep hits with
at least ``frame.MIN_LIDAR_POINTS`` returns, real and synthetic alike; the moving ones
below that are reported as ``moving_vehicle_keyframes_few_lidar_points``; cells in the
filter grid; a cell is *occupied* when P_S + P_D >= 0.5 and *dynamic* when P_D > P_S; box
footprints are grown by ``margin_m`` for occupied cells, since LiDAR evidence spreads past
the box edge):
    dynamic_detection_rate: of moving-vehicle keyframes with >= 1 occupied footprint cell
        (observed; the others are reported as ``moving_vehicle_keyframes_unobserved``), the
        fraction whose occupied cells have a dynamic share sum(P_D) / sum(P_S + P_D) >= 0.5;
    velocity_error_median_mps: median |v_cell - v_truth| over the occupied, velocity-valid
        footprint cells of moving vehicles;
    velocity_error_along_median_mps: over the same cells, the signed median of the error's
        component along the truth's direction of motion (< 0: the cells are slower than the
        vehicle, e.g. lagging an acceleration); velocity_error_cross_median_mps: the median
        absolute component across it;
    velocity_error_median_{dynamic,static}_cells_mps: velocity_error_median_mps over the
        cells the filter calls dynamic / static (over velocity_cells_{dynamic,static}): a
        mover's cells left static hold the velocity of particles the measurements barely
        tested, and on real scans they carry most of the error;
    moving_vehicles: the distinct moving vehicles behind the observed moving-vehicle
        keyframes; moving_keyframes_top_vehicle_share: the share of those keyframes that the
        most-seen one holds (a detection rate over few vehicles is a statement about them);
    object_velocity_error_median_mps: median over the moving-vehicle keyframes with such
        cells of |occupancy-weighted mean cell velocity - v_truth| (the vehicle as a whole:
        a velocity shear along the footprint cancels here, a bias does not);
    velocity_error_median_{steady,accelerating,braking}_mps: velocity_error_median_mps over
        the keyframes where the vehicle's speed changes by less than ACCEL_THRESHOLD_MPS2 /
        speeds up / slows down by more (the rate of change of the truth speed, a central
        difference over +- ACCEL_WINDOW_S; NaN where no keyframe is in that phase), over
        velocity_cells_{steady,accelerating,braking} cells;
    parked_false_dynamic_rate: dynamic fraction of the occupied footprint cells of parked
        vehicles;
    static_false_dynamic_rate: dynamic fraction of occupied static-world cells (synthetic:
        inside static boxes; real: outside every annotation box grown by 1 m);
    occupied_agreement / free_agreement (synthetic): fraction of occupied cells inside a
        (grown) truth footprint / of free cells (P_F >= 0.5) outside every truth footprint;
    static_false_dynamic_by_{range,previous_state,situation}: the static cells and their
        dynamic ones per band of range from the ego, per state of the same place at the
        previous keyframe and per situation (:mod:`.breakdown`), each row
        ``{"total", "dynamic", "rate", "share"}`` (share: of all false-dynamic cells);
    moving_missed_by_{range,speed,support,previous_state}: the observed moving-vehicle
        keyframes and the missed ones per band (previous_state: what most of the occupied
        footprint was at the previous keyframe), each row ``{"total", "missed", "rate",
        "share"}``;
        moving_missed_by_cause: the missed ones per first cause that applies.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.evaluation.breakdown import Breakdown

PHASES = ("steady", "accelerating", "braking")


@dataclass
class EvalCounts:
    """Pooled counts over scenes; :meth:`report` turns them into the rates."""

    moving_seen: int = 0
    moving_detected: int = 0
    moving_unobserved: int = 0
    #: moving-vehicle keyframes left out for fewer than MIN_LIDAR_POINTS returns
    moving_few_points: int = 0
    velocity_errors: list[NDArray[np.float64]] = field(default_factory=list)
    along_errors: list[NDArray[np.float64]] = field(default_factory=list)
    cross_errors: list[NDArray[np.float64]] = field(default_factory=list)
    velocity_errors_dynamic: list[NDArray[np.float64]] = field(default_factory=list)
    velocity_errors_static: list[NDArray[np.float64]] = field(default_factory=list)
    object_errors: list[float] = field(default_factory=list)
    #: observed moving-vehicle keyframes per vehicle (instance key)
    moving_keyframes_by_vehicle: dict[str, int] = field(default_factory=dict)
    phase_errors: dict[str, list[NDArray[np.float64]]] = field(
        default_factory=lambda: {p: [] for p in PHASES}
    )
    parked_cells: int = 0
    parked_dynamic: int = 0
    static_cells: int = 0
    static_dynamic: int = 0
    occupied_cells: int = 0
    occupied_in_truth: int = 0
    free_cells: int = 0
    free_outside_truth: int = 0
    keyframes: int = 0
    scenes: list[str] = field(default_factory=list)
    breakdown: Breakdown = field(default_factory=Breakdown)

    def report(self) -> dict[str, Any]:
        def rate(a: int, b: int) -> float:
            return float(a / b) if b else float("nan")

        def median(parts: list[NDArray[np.float64]]) -> float:
            values = np.concatenate(parts) if parts else np.zeros(0)
            return float(np.median(values)) if values.size else float("nan")

        def cells(parts: list[NDArray[np.float64]]) -> int:
            return int(sum(e.size for e in parts))

        return {
            "dynamic_detection_rate": rate(
                self.moving_detected, self.moving_seen - self.moving_unobserved
            ),
            "velocity_error_median_mps": median(self.velocity_errors),
            "velocity_error_along_median_mps": median(self.along_errors),
            "velocity_error_cross_median_mps": median(self.cross_errors),
            "object_velocity_error_median_mps": (
                float(np.median(self.object_errors)) if self.object_errors else float("nan")
            ),
            **{f"velocity_error_median_{p}_mps": median(self.phase_errors[p]) for p in PHASES},
            "velocity_error_median_dynamic_cells_mps": median(self.velocity_errors_dynamic),
            "velocity_error_median_static_cells_mps": median(self.velocity_errors_static),
            **{f"velocity_cells_{p}": cells(self.phase_errors[p]) for p in PHASES},
            "parked_false_dynamic_rate": rate(self.parked_dynamic, self.parked_cells),
            "static_false_dynamic_rate": rate(self.static_dynamic, self.static_cells),
            "occupied_agreement": rate(self.occupied_in_truth, self.occupied_cells),
            "free_agreement": rate(self.free_outside_truth, self.free_cells),
            "moving_vehicle_keyframes": self.moving_seen,
            "moving_vehicle_keyframes_unobserved": self.moving_unobserved,
            "moving_vehicle_keyframes_few_lidar_points": self.moving_few_points,
            "velocity_cells": cells(self.velocity_errors),
            "velocity_cells_dynamic": cells(self.velocity_errors_dynamic),
            "velocity_cells_static": cells(self.velocity_errors_static),
            "moving_vehicles": len(self.moving_keyframes_by_vehicle),
            "moving_keyframes_top_vehicle_share": rate(
                max(self.moving_keyframes_by_vehicle.values(), default=0),
                sum(self.moving_keyframes_by_vehicle.values()),
            ),
            "parked_cells": self.parked_cells,
            "static_cells": self.static_cells,
            "keyframes": self.keyframes,
            "scenes": list(self.scenes),
            **self.breakdown.report(),
        }
