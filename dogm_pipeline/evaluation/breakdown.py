"""Where the filter goes wrong: false-dynamic static cells and missed movers, broken down.

Static cells (the occupied static-world cells of :mod:`.counts`) are counted, with their
dynamic ones, per band of range from the ego (the grid centre), per state of the same world
place at the previous keyframe, and per situation; missed movers (moving-vehicle keyframes
that are observed but not detected) per band of range, speed and occupied footprint area,
and per first cause that applies. Every table is ``{label: [total, bad]}`` in
:class:`Breakdown`; :meth:`Breakdown.report` turns it into rates and shares.

Previous state (exclusive; of the previous keyframe's output at the same world place):
    ``unknown`` (P_U >= 0.5: the cell is seen for the first time, e.g. out of an occlusion
    or into the LiDAR's reach), ``free`` (P_F >= 0.5: occupancy entered believed free
    space), ``occupied`` (P_S + P_D >= 0.5), ``mixed`` (none of them), ``new_to_grid`` (the
    previous grid did not cover it), ``first_keyframe``.
Situations (not exclusive, so shares may sum past 1):
    ``grid_edge_2m`` (within 2 m of the grid border), ``close_to_ego_5m``,
    ``near_object_2m`` (within 2 m of a truth object's box), ``not_measured`` (occupied in
    the output but not in this sweep's measurement, z_occ < 0.5: remembered occupancy; only
    when the measurement is known).
Movers are also counted by the previous state of their footprint: the previous state (as
above) that holds most of the mover's occupied footprint cells, i.e. what it moved into. A
mover that enters believed-free space (``free``) shows its motion where it enters; one
that moves into cells it or another object hid (``occupied``, ``unknown``: a car driving
away from the sensor, a car in a queue) leaves free space behind it only.
Missed-mover causes (exclusive, the first that applies):
    ``little_support`` (an occupied footprint area below ``LITTLE_SUPPORT_M2``: few points
    on it), ``first_seconds`` (in view for less than 2 s), ``slow`` (< 2 m/s), ``far``
    (> 30 m), ``other``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.filter.frames import DogmFrame
from dogm_pipeline.filter.particle_filter import shift_grid

#: range bands of the static cells, metres from the ego (upper edges; the last is open)
STATIC_RANGE_EDGES_M = (5.0, 10.0, 20.0, 30.0, 40.0)
#: range bands of the movers (centre of the box), metres
MOVER_RANGE_EDGES_M = (10.0, 20.0, 30.0)
#: speed bands of the movers, m/s
MOVER_SPEED_EDGES_MPS = (2.0, 5.0, 10.0)
#: occupied footprint area of the movers, m^2
MOVER_SUPPORT_EDGES_M2 = (0.5, 2.0)
#: a missed mover with a smaller occupied footprint area is missed for "little_support"
LITTLE_SUPPORT_M2 = 0.5
#: situations of the static cells, metres
EDGE_BAND_M = 2.0
CLOSE_TO_EGO_M = 5.0
NEAR_OBJECT_M = 2.0
#: a missed mover in view for less than this is missed in its "first_seconds"
NEW_IN_VIEW_S = 2.0
SLOW_MPS = 2.0
FAR_M = 30.0

PREVIOUS_STATES = ("unknown", "free", "occupied", "mixed", "new_to_grid", "first_keyframe")
SITUATIONS = ("grid_edge_2m", "close_to_ego_5m", "near_object_2m", "not_measured")
MISSED_CAUSES = ("little_support", "first_seconds", "slow", "far", "other")


def band_labels(edges: Sequence[float], unit: str) -> tuple[str, ...]:
    """``("0-5 m", "5-10 m", ..., "40+ m")`` for upper band edges ``edges``."""
    lo = [0.0, *edges]
    out = [f"{_num(a)}-{_num(b)} {unit}" for a, b in zip(lo[:-1], edges, strict=True)]
    return (*out, f"{_num(edges[-1])}+ {unit}")


def _num(x: float) -> str:
    return f"{x:g}"


def band_of(value: float, edges: Sequence[float], labels: Sequence[str]) -> str:
    """The label of the band holding ``value`` (bands [lo, hi))."""
    return labels[int(np.searchsorted(np.asarray(edges), value, side="right"))]


STATIC_RANGE_BANDS = band_labels(STATIC_RANGE_EDGES_M, "m")
MOVER_RANGE_BANDS = band_labels(MOVER_RANGE_EDGES_M, "m")
MOVER_SPEED_BANDS = band_labels(MOVER_SPEED_EDGES_MPS, "m/s")
MOVER_SUPPORT_BANDS = band_labels(MOVER_SUPPORT_EDGES_M2, "m2")


def _table(labels: Sequence[str]) -> dict[str, list[int]]:
    return {label: [0, 0] for label in labels}


@dataclass
class Breakdown:
    """Pooled tables ``{label: [total, bad]}``: static cells / dynamic ones, moving-vehicle
    keyframes / missed ones."""

    static_by_range: dict[str, list[int]] = field(
        default_factory=lambda: _table(STATIC_RANGE_BANDS)
    )
    static_by_previous: dict[str, list[int]] = field(
        default_factory=lambda: _table(PREVIOUS_STATES)
    )
    static_by_situation: dict[str, list[int]] = field(default_factory=lambda: _table(SITUATIONS))
    movers_by_range: dict[str, list[int]] = field(default_factory=lambda: _table(MOVER_RANGE_BANDS))
    movers_by_speed: dict[str, list[int]] = field(default_factory=lambda: _table(MOVER_SPEED_BANDS))
    movers_by_support: dict[str, list[int]] = field(
        default_factory=lambda: _table(MOVER_SUPPORT_BANDS)
    )
    movers_by_previous: dict[str, list[int]] = field(
        default_factory=lambda: _table(PREVIOUS_STATES)
    )
    missed_by_cause: dict[str, int] = field(default_factory=lambda: dict.fromkeys(MISSED_CAUSES, 0))

    def add_static(
        self,
        frame: DogmFrame,
        static: NDArray[np.bool_],
        previous: DogmFrame | None,
        near_objects: NDArray[np.bool_],
        measured: NDArray[np.bool_] | None,
        previous_masks: dict[str, NDArray[np.bool_]] | None = None,
    ) -> None:
        """Add one frame's static cells ``static`` (H, W) bool (occupied static-world cells).

        Args:
            frame: the scored frame.
            previous: the previous keyframe's frame of the same scene (None: the first).
            near_objects: (H, W) bool, cells within NEAR_OBJECT_M of a truth object's box.
            measured: (H, W) bool, occupied in this sweep's measurement (None: unknown).
            previous_masks: :func:`previous_state_masks` of (frame, previous) when the
                caller has them (None: computed here).
        """
        st = frame.states
        dyn = static & (st[2] > st[1])
        dist = ego_distance_m(frame)
        labels = np.searchsorted(np.asarray(STATIC_RANGE_EDGES_M), dist[static], side="right")
        bad = np.searchsorted(np.asarray(STATIC_RANGE_EDGES_M), dist[dyn], side="right")
        for i, label in enumerate(STATIC_RANGE_BANDS):
            self.static_by_range[label][0] += int((labels == i).sum())
            self.static_by_range[label][1] += int((bad == i).sum())
        if previous_masks is None:
            previous_masks = previous_state_masks(frame, previous)
        for label, mask in previous_masks.items():
            self.static_by_previous[label][0] += int((static & mask).sum())
            self.static_by_previous[label][1] += int((dyn & mask).sum())
        situations = {
            "grid_edge_2m": edge_distance_m(frame) < EDGE_BAND_M,
            "close_to_ego_5m": dist < CLOSE_TO_EGO_M,
            "near_object_2m": near_objects,
        }
        if measured is not None:
            situations["not_measured"] = ~measured
        for label, mask in situations.items():
            self.static_by_situation[label][0] += int((static & mask).sum())
            self.static_by_situation[label][1] += int((dyn & mask).sum())

    def add_mover(
        self,
        *,
        detected: bool,
        range_m: float,
        speed_mps: float,
        area_m2: float,
        in_view_s: float,
        previous_state: str,
    ) -> None:
        """Add one observed moving-vehicle keyframe (``area_m2``: its occupied footprint
        area; ``in_view_s``: time since it came into view, NaN when unknown;
        ``previous_state``: one of PREVIOUS_STATES, see :func:`mover_previous_state`)."""
        missed = int(not detected)
        for table, value, edges, labels in (
            (self.movers_by_range, range_m, MOVER_RANGE_EDGES_M, MOVER_RANGE_BANDS),
            (self.movers_by_speed, speed_mps, MOVER_SPEED_EDGES_MPS, MOVER_SPEED_BANDS),
            (self.movers_by_support, area_m2, MOVER_SUPPORT_EDGES_M2, MOVER_SUPPORT_BANDS),
        ):
            row = table[band_of(value, edges, labels)]
            row[0] += 1
            row[1] += missed
        row = self.movers_by_previous[previous_state]
        row[0] += 1
        row[1] += missed
        if missed:
            self.missed_by_cause[missed_cause(area_m2, in_view_s, speed_mps, range_m)] += 1

    def report(self) -> dict[str, Any]:
        """The report keys of the breakdown (see :mod:`.counts`)."""
        dyn = sum(bad for _, bad in self.static_by_range.values())
        missed = sum(bad for _, bad in self.movers_by_range.values())
        return {
            "static_false_dynamic_by_range": _rates(self.static_by_range, "dynamic", dyn),
            "static_false_dynamic_by_previous_state": _rates(
                self.static_by_previous, "dynamic", dyn
            ),
            "static_false_dynamic_by_situation": _rates(self.static_by_situation, "dynamic", dyn),
            "moving_missed_by_range": _rates(self.movers_by_range, "missed", missed),
            "moving_missed_by_speed": _rates(self.movers_by_speed, "missed", missed),
            "moving_missed_by_support": _rates(self.movers_by_support, "missed", missed),
            "moving_missed_by_previous_state": _rates(self.movers_by_previous, "missed", missed),
            "moving_missed_by_cause": dict(self.missed_by_cause),
        }


def _rates(table: dict[str, list[int]], bad_name: str, all_bad: int) -> dict[str, dict[str, Any]]:
    """``{label: {"total", bad_name, "rate", "share"}}``: rate = bad / total of the row,
    share = the row's part of ``all_bad``, all the bad ones (NaN where it divides by 0)."""
    out = {}
    for label, (total, bad) in table.items():
        out[label] = {
            "total": total,
            bad_name: bad,
            "rate": bad / total if total else float("nan"),
            "share": bad / all_bad if all_bad else float("nan"),
        }
    return out


def missed_cause(area_m2: float, in_view_s: float, speed_mps: float, range_m: float) -> str:
    """The first of MISSED_CAUSES that applies to a missed mover."""
    if area_m2 < LITTLE_SUPPORT_M2:
        return "little_support"
    if np.isfinite(in_view_s) and in_view_s < NEW_IN_VIEW_S:
        return "first_seconds"
    if speed_mps < SLOW_MPS:
        return "slow"
    if range_m > FAR_M:
        return "far"
    return "other"


def mover_previous_state(
    footprint: NDArray[np.bool_], previous_masks: dict[str, NDArray[np.bool_]]
) -> str:
    """The one of PREVIOUS_STATES that holds most cells of ``footprint`` (H, W) bool (a
    mover's occupied footprint cells); ties go to the earlier state of PREVIOUS_STATES."""
    counts = [int((footprint & previous_masks[s]).sum()) for s in PREVIOUS_STATES]
    return PREVIOUS_STATES[int(np.argmax(counts))]


def ego_distance_m(frame: DogmFrame) -> NDArray[np.float64]:
    """(H, W) float64 distance of every cell centre from the grid centre (the ego), metres."""
    xy = frame.grid.cell_centers_local()
    return np.hypot(xy[..., 0], xy[..., 1])


def edge_distance_m(frame: DogmFrame) -> NDArray[np.float64]:
    """(H, W) float64 distance of every cell centre from the nearest grid border, metres."""
    n = frame.grid.size_cells
    idx = np.arange(n)
    d = (np.minimum(idx, n - 1 - idx) + 0.5) * frame.grid.resolution_m
    return np.minimum(d[:, None], d[None, :])


def previous_state_masks(
    frame: DogmFrame, previous: DogmFrame | None
) -> dict[str, NDArray[np.bool_]]:
    """(H, W) bool masks of PREVIOUS_STATES for the cells of ``frame``: what the previous
    keyframe's output said at the same world place (grids move by whole cells)."""
    shape = frame.grid.shape
    none = np.zeros(shape, bool)
    if previous is None:
        return {**{s: none for s in PREVIOUS_STATES[:-1]}, "first_keyframe": np.ones(shape, bool)}
    res = frame.grid.resolution_m
    dkx = int(round((frame.grid_pose.x_m - previous.grid_pose.x_m) / res))
    dky = int(round((frame.grid_pose.y_m - previous.grid_pose.y_m) / res))
    covered = shift_grid(np.ones(shape, bool), dkx, dky)
    st = np.stack([shift_grid(s, dkx, dky) for s in previous.states])
    unknown = covered & (st[3] >= 0.5)
    free = covered & (st[0] >= 0.5)
    occupied = covered & ((st[1] + st[2]) >= 0.5)
    mixed = covered & ~unknown & ~free & ~occupied
    return {
        "unknown": unknown,
        "free": free,
        "occupied": occupied,
        "mixed": mixed,
        "new_to_grid": ~covered,
        "first_keyframe": none,
    }
