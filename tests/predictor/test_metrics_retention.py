"""Vehicle retention (the paper's Table II) on constructed windows."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from predictor.metrics import MetricInputError, RetentionAccumulator

H = W = 24
P = 4


def _window_with_moving_car(
    car_id: int = 1, size: int = 4, start_col: int = 2, row: int = 10, step_cols: int = 2
) -> np.ndarray:
    """(P + 1, H, W) instance ids: a size x size car moving ``step_cols`` per keyframe."""
    inst = np.zeros((P + 1, H, W), dtype=np.int64)
    for k in range(P + 1):
        c = start_col + k * step_cols
        inst[k, row : row + size, c : c + size] = car_id
    return inst


def _perfect_prediction(inst: np.ndarray, car_id: int = 1) -> np.ndarray:
    return (inst[1:] == car_id).astype(np.float32) * 0.9


def _run(pred, inst, dynamic) -> dict:
    acc = RetentionAccumulator()
    acc.update_window(pred, inst, dynamic)
    return acc.compute()


DYNAMIC_1 = np.array([False, True])  # id 1 dynamic
STATIC_1 = np.array([False, False])


def test_perfect_prediction_is_retained() -> None:
    inst = _window_with_moving_car()
    r = _run(_perfect_prediction(inst), inst, DYNAMIC_1)
    assert r["dynamic"] == {
        "retained": 1,
        "total": 1,
        "percent": 100.0,
        "never_judged": 0,
        "lost_at_step": [],
    }
    assert r["static"]["total"] == 0 and math.isnan(r["static"]["percent"])


def test_vanished_prediction_is_lost() -> None:
    inst = _window_with_moving_car()
    pred = _perfect_prediction(inst)
    pred[2:] = 0.0  # the car fades away from t+3 on
    r = _run(pred, inst, DYNAMIC_1)
    assert (r["dynamic"]["retained"], r["dynamic"]["total"]) == (0, 1)
    assert r["dynamic"]["percent"] == 0.0
    assert r["dynamic"]["lost_at_step"] == [0, 0, 1]  # first lost at t+3


def test_prediction_shifted_by_one_cell_is_kept_by_two_is_lost() -> None:
    """A 4 x 4 car: one column off leaves 12 overlapping cells (>= 10), two leave 8."""
    inst = _window_with_moving_car()
    pred = _perfect_prediction(inst)
    one_off = np.roll(pred, 1, axis=2)
    two_off = np.roll(pred, 2, axis=2)
    assert _run(one_off, inst, DYNAMIC_1)["dynamic"]["retained"] == 1
    assert _run(two_off, inst, DYNAMIC_1)["dynamic"]["retained"] == 0


def test_probability_threshold_is_strict() -> None:
    inst = _window_with_moving_car()
    footprint = (inst[1:] == 1).astype(np.float32)
    assert _run(footprint * 0.3, inst, STATIC_1)["static"]["retained"] == 0
    assert _run(footprint * 0.31, inst, STATIC_1)["static"]["retained"] == 1


def test_small_footprint_is_not_judged_at_that_step() -> None:
    """The car leaves the grid: at t+4 only 2 x 4 = 8 of its cells remain inside.

    At that step (8 < 10 cells) an empty prediction does not lose it.
    """
    inst = np.zeros((P + 1, H, W), dtype=np.int64)
    for k, c in enumerate([14, 16, 18, 20, 22]):  # cols c..c+3, clipped at W = 24
        inst[k, 5:9, c : c + 4] = 1
    sizes = [(inst[k] == 1).sum() for k in range(P + 1)]
    assert sizes == [16, 16, 16, 16, 8]
    pred = _perfect_prediction(inst)
    pred[3] = 0.0  # nothing predicted at t+4, where only 8 cells are inside the grid
    r = _run(pred, inst, STATIC_1)
    assert r["static"]["retained"] == 1 and r["static"]["never_judged"] == 0
    pred[2] = 0.0  # but at t+3 it had 16 cells: lost
    assert _run(pred, inst, STATIC_1)["static"]["retained"] == 0


def test_small_vehicle_never_judged_counts_as_retained() -> None:
    inst = _window_with_moving_car(size=3)  # 9 cells at every step
    r = _run(np.zeros((P, H, W), np.float32), inst, STATIC_1)
    assert r["static"]["retained"] == 1
    assert r["static"]["never_judged"] == 1


def test_only_instances_present_at_t_are_followed() -> None:
    inst = _window_with_moving_car(car_id=1)
    inst[1:, 0:4, 0:4] = 2  # car 2 appears at t+1, never predicted
    r = _run(_perfect_prediction(inst, car_id=1), inst, np.array([False, True, False]))
    assert r["dynamic"]["total"] == 1 and r["static"]["total"] == 0


def test_dynamic_and_static_counted_apart_and_batch_update() -> None:
    inst = _window_with_moving_car(car_id=1)
    inst[:, 18:22, 2:6] = 2  # a parked car
    dynamic = np.array([False, True, False])
    pred = _perfect_prediction(inst, 1)
    pred_lost_static = pred.copy()  # the parked car is never predicted
    acc = RetentionAccumulator()
    acc.update(
        np.stack([pred + (inst[1:] == 2) * 0.9, pred_lost_static]),
        np.stack([inst, inst]),
        np.stack([dynamic, dynamic]),
    )
    r = acc.compute()
    assert (r["dynamic"]["retained"], r["dynamic"]["total"]) == (2, 2)
    assert (r["static"]["retained"], r["static"]["total"]) == (1, 2)
    assert r["static"]["percent"] == 50.0
    assert r["static"]["lost_at_step"] == [1]

    # Merge of two single-window accumulators equals the batch.
    a, b = RetentionAccumulator(), RetentionAccumulator()
    a.update_window(pred + (inst[1:] == 2) * 0.9, inst, dynamic)
    b.update_window(pred_lost_static, inst, dynamic)
    assert pickle.loads(pickle.dumps(a)).merge(b).compute() == r


@pytest.mark.parametrize(
    ("pred_shape", "inst_shape", "dynamic", "match"),
    [
        ((P, H, W), (P, H, W), np.array([False, True]), "instance must be"),
        ((P, H, W), (P + 1, H, W), np.array([0, 1]), "instance_dynamic must be"),
        ((P, H, W), (P + 1, H, W), np.array([False]), "no entry in instance_dynamic"),
    ],
)
def test_bad_inputs(pred_shape, inst_shape, dynamic, match) -> None:
    inst = np.zeros(inst_shape, dtype=np.int64)
    inst[..., 0, 0] = 1
    with pytest.raises(MetricInputError, match=match):
        RetentionAccumulator().update_window(np.zeros(pred_shape), inst, dynamic)
    with pytest.raises(MetricInputError, match="min_cells"):
        RetentionAccumulator(min_cells=0)
    with pytest.raises(MetricInputError, match="different settings"):
        RetentionAccumulator().merge(RetentionAccumulator(min_cells=5))
