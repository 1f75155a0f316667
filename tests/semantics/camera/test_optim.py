"""The camera optimiser's learning-rate schedule: warm-up, cosine decay, resume."""

from __future__ import annotations

import math

import pytest
import torch

from dogm_pipeline.errors import ConfigError
from dogm_pipeline.semantics.camera.config import CameraOptimConfig
from dogm_pipeline.semantics.camera.optim import ScheduledAdam, lr_factor
from dogm_pipeline.semantics.camera.training import run_steps
from predictor.engine import TrainConfig

COSINE = CameraOptimConfig(learning_rate=2e-3, lr_schedule="cosine", warmup_steps=10)


def test_constant_schedule_is_one() -> None:
    optim = CameraOptimConfig()
    assert [lr_factor(optim, s, 100) for s in (0, 50, 99)] == [1.0, 1.0, 1.0]


def test_cosine_warms_up_linearly_then_decays_to_zero() -> None:
    total = 110
    factors = [lr_factor(COSINE, s, total) for s in range(total)]
    assert factors[:10] == pytest.approx([(s + 1) / 10 for s in range(10)])
    assert factors[10] == pytest.approx(1.0)
    # half-way through the decay: 0.5; the last step is just above zero
    assert factors[60] == pytest.approx(0.5)
    assert 0 < factors[-1] < 1e-3
    decay = factors[10:]
    assert all(a > b for a, b in zip(decay, decay[1:], strict=False))
    assert lr_factor(COSINE, 500, total) == 0.0  # past the horizon: stays at zero
    # no horizon: warm-up, then constant
    assert lr_factor(COSINE, 5, None) == pytest.approx(0.6)
    assert lr_factor(COSINE, 400, None) == 1.0


def _adam(total_steps: int | None) -> tuple[torch.nn.Linear, ScheduledAdam]:
    torch.manual_seed(0)
    model = torch.nn.Linear(3, 1)
    return model, ScheduledAdam(model.parameters(), COSINE, total_steps)


def _steps(model: torch.nn.Linear, opt: ScheduledAdam, n: int) -> list[float]:
    lrs = []
    for _ in range(n):
        opt.zero_grad()
        model(torch.ones(2, 3)).sum().backward()
        opt.step()
        lrs.append(opt.param_groups[0]["lr"])
    return lrs


def test_scheduled_adam_applies_the_factor_and_resumes_where_it_stopped() -> None:
    model, opt = _adam(40)
    lrs = _steps(model, opt, 40)
    expected = [COSINE.learning_rate * lr_factor(COSINE, s, 40) for s in range(40)]
    assert lrs == pytest.approx(expected)

    # stop after 25 steps, restore into a fresh optimiser: the next rates are those of 25..39
    model_a, opt_a = _adam(40)
    _steps(model_a, opt_a, 25)
    state = opt_a.state_dict()
    model_b, opt_b = _adam(40)
    model_b.load_state_dict(model_a.state_dict())
    opt_b.load_state_dict(state)
    assert _steps(model_b, opt_b, 15) == pytest.approx(expected[25:])
    assert torch.equal(model_b.weight, model.weight)


def test_run_steps_is_the_engine_horizon() -> None:
    assert run_steps(TrainConfig(steps=123), 50, 4) == 123
    # 50 samples in batches of 4: 13 batches per epoch (the last one short)
    assert run_steps(TrainConfig(epochs=3, steps=None), 50, 4) == 3 * 13
    assert run_steps(TrainConfig(epochs=3, steps=None), 0, 4) is None


@pytest.mark.parametrize(
    "kwargs",
    [{"lr_schedule": "step"}, {"warmup_steps": -1}, {"dice_weight": -0.5}],
    ids=["schedule", "warmup", "dice"],
)
def test_optim_config_rejects_bad_schedules_and_weights(kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigError, match="optim\\."):
        CameraOptimConfig(**kwargs)  # type: ignore[arg-type]


def test_cosine_factor_formula() -> None:
    total, step = 110, 35
    p = (step - 10) / 100
    assert lr_factor(COSINE, step, total) == pytest.approx(0.5 * (1 + math.cos(math.pi * p)))
