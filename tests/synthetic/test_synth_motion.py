"""The scene plans: ego and agent motion stays within the limits the generator promises."""

from __future__ import annotations

import numpy as np
import pytest

from dogm_pipeline.synthetic import network
from dogm_pipeline.synthetic.agents import KIND_PEDESTRIAN, plan_scene
from dogm_pipeline.synthetic.collision import CollisionChecker
from dogm_pipeline.synthetic.config import SynthConfig
from dogm_pipeline.synthetic.paths import SpeedLimits, filleted_path, speed_profile

WORLD = network.build_static_world(np.random.default_rng([0, 0]))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_scene_plan_limits(seed: int) -> None:
    cfg = SynthConfig(duration_s=20.0, seed=seed)
    plan = plan_scene(np.random.default_rng([seed, 1, 0]), WORLD, cfg)
    t = np.arange(0.0, 20.0 + 1e-9, 0.05)
    pose, vel, _, _ = plan.ego.state(t)
    yaw_rate = np.abs(np.diff(pose[:, 2])) / 0.05
    speed = np.hypot(vel[:, 0], vel[:, 1])
    assert yaw_rate.max() <= 0.31
    assert speed.max() > 5.0 and speed.min() < 0.05  # drives and stops
    assert np.all(network.surface_class(WORLD, pose[:, 0], pose[:, 1]) == 0)  # on the road
    moving = [a for a in plan.agents if not a.parked and a.kind != KIND_PEDESTRIAN]
    assert len(moving) >= cfg.num_moving_vehicles // 2
    for agent in plan.agents:
        p, v, _, present = agent.state(t)
        s = np.hypot(v[present, 0], v[present, 1])
        assert s.max(initial=0.0) <= 15.0 + 1e-9, agent.name
        surface = network.surface_class(WORLD, p[present, 0], p[present, 1])
        if agent.kind == KIND_PEDESTRIAN:
            # On the sidewalks, but for at most one street crossing (one run on the road).
            on_road = np.nonzero(surface == 0)[0]
            assert np.all(np.diff(on_road) == 1), agent.name
            assert np.all(surface[surface != 0] == 1), agent.name
        elif agent.category != "vehicle.bicycle" or not agent.parked:
            assert np.all(surface == 0), agent.name
        if agent.parked:
            np.testing.assert_array_equal(v, 0.0)
    # No two agents (nor an agent and the ego) overlap at any time.
    checker = CollisionChecker(20.0)
    checker.add(plan.ego)
    for agent in plan.agents:
        assert not checker.collides(agent), agent.name
        checker.add(agent)


def test_speed_profile_brakes_to_a_stop_and_waits() -> None:
    path = filleted_path(np.array([[0.0, 0.0], [200.0, 0.0]]), 12.0)
    limits = SpeedLimits(cruise_mps=10.0, decel_mps2=2.5)
    t, s, v = speed_profile(path, limits, [(60.0, 3.0)], 20.0)
    stopped = v < 1e-9
    assert abs(s[stopped][0] - 60.0) < 0.5
    assert 2.9 <= stopped.sum() * 0.01 <= 3.2
    drop = -np.diff(v)
    assert drop.max() <= 0.2  # the last step to 0 from the creep speed
    # Otherwise within twice the braking limit (the limit curve is linear between path points).
    assert np.sort(drop)[-2] <= 2.0 * 2.5 * 0.01
    assert v.max() <= 10.0 and s[-1] > 100.0
