"""The ego and the agents of a scene: seeded choices of class, size, route and speed.

Every trajectory is a pure function of the seed and time: a path (see :mod:`paths`) and a
speed profile sampled every 10 ms, interpolated at any time. The ego drives a street-grid
route, turns at intersections (yaw rate <= 0.3 rad/s) and waits once, preferably before an
intersection. Moving vehicles take turns in TRAFFIC_ROLES: ahead of the ego in its lane,
queueing behind it, oncoming, crossing the intersection it waits at, or anywhere near its
route. Parked vehicles stand in the parking lanes, pedestrians walk (or stand) on the
sidewalks around a block or cross a street at a corner, cyclists ride at the road edge. Candidates that would overlap an
accepted agent at any time are redrawn (up to 25 times, then dropped).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.synthetic import network
from dogm_pipeline.synthetic.collision import CollisionChecker
from dogm_pipeline.synthetic.config import SynthConfig
from dogm_pipeline.synthetic.paths import (
    Path,
    SpeedLimits,
    filleted_path,
    random_route,
    reversed_path,
    speed_profile,
    sub_path,
)
from dogm_pipeline.synthetic.rig import EGO_LENGTH_M, EGO_WIDTH_M

KIND_VEHICLE = "vehicle"
KIND_CYCLE = "cycle"
KIND_PEDESTRIAN = "pedestrian"

#: category -> (width, length, height) nominal metres, cruise speed range m/s.
_MOVING_CLASSES: tuple[tuple[str, tuple[float, float, float], tuple[float, float], float], ...] = (
    ("vehicle.car", (1.9, 4.6, 1.65), (7.0, 13.0), 0.55),
    ("vehicle.truck", (2.5, 7.2, 3.1), (6.0, 10.0), 0.12),
    ("vehicle.bus.rigid", (2.9, 11.0, 3.4), (6.0, 9.0), 0.08),
    ("vehicle.emergency.police", (1.9, 4.8, 1.6), (8.0, 14.0), 0.08),
    ("vehicle.motorcycle", (0.8, 2.1, 1.5), (8.0, 15.0), 0.17),
)
_PARKED_CLASSES: tuple[tuple[str, tuple[float, float, float], float], ...] = (
    ("vehicle.car", (1.9, 4.5, 1.6), 0.7),
    ("vehicle.truck", (2.4, 6.8, 2.9), 0.12),
    ("vehicle.trailer", (2.4, 8.0, 3.2), 0.08),
    ("vehicle.construction", (2.7, 6.0, 3.0), 0.05),
    ("vehicle.bicycle", (0.6, 1.75, 1.1), 0.05),
)


@dataclass(frozen=True, kw_only=True)
class Agent:
    """One moving or parked object (or the ego, with ``category`` "ego").

    Attributes:
        name: stable name within the scene (seeds its tokens).
        category: nuScenes category name.
        kind: KIND_VEHICLE, KIND_CYCLE or KIND_PEDESTRIAN.
        size_wlh_m: (width, length, height) metres, nuScenes' order.
        parked: never moves (parked vehicles, parked bicycles).
        path: the path followed.
        t_s, s_m, v_mps: (F,) float64 speed profile along the path, every 10 ms from 0.
        vanishes: leaves the world (``present`` false) once it reaches the end of its path.
    """

    name: str
    category: str
    kind: str
    size_wlh_m: tuple[float, float, float]
    parked: bool
    path: Path
    t_s: NDArray[np.float64]
    s_m: NDArray[np.float64]
    v_mps: NDArray[np.float64]
    vanishes: bool

    def state(
        self, time_s: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Flat state at times (N,) seconds from the scene start.

        Returns:
            pose (N, 3) float64 (x_m, y_m, yaw_rad) world; velocity (N, 2) float64 m/s world;
            yaw_rate (N,) float64 rad/s; present (N,) bool. Poses of absent times are NaN.
        """
        t = np.asarray(time_s, dtype=np.float64)
        s = np.interp(t, self.t_s, self.s_m)
        v = np.interp(t, self.t_s, self.v_mps)
        x = np.interp(s, self.path.s_m, self.path.x_m)
        y = np.interp(s, self.path.s_m, self.path.y_m)
        yaw = np.interp(s, self.path.s_m, self.path.yaw_rad)
        kappa = np.interp(s, self.path.s_m, self.path.curvature_per_m)
        pose = np.stack([x, y, yaw], axis=-1)
        vel = np.stack([v * np.cos(yaw), v * np.sin(yaw)], axis=-1)
        yaw_rate = v * kappa
        present = np.ones(t.shape, dtype=bool)
        if self.vanishes:
            present = s < self.path.length_m - 0.05
            pose[~present] = np.nan
            vel[~present] = np.nan
            yaw_rate = np.where(present, yaw_rate, np.nan)
        return pose, vel, yaw_rate, present


@dataclass(frozen=True, kw_only=True)
class ScenePlan:
    """The ego and the agents of one scene."""

    ego: Agent
    agents: tuple[Agent, ...]


def plan_scene(rng: np.random.Generator, world: network.StaticWorld, cfg: SynthConfig) -> ScenePlan:
    """Seeded ego route and agents around it, free of collisions over the scene."""
    streets = world.street_coords_m
    duration = float(cfg.num_keyframes - 1) * 0.5
    ego, route = _plan_ego(rng, streets, duration)
    near_edges = _edges_near(ego, streets)
    accepted: list[Agent] = []
    checker = CollisionChecker(duration)
    checker.add(ego)
    for i in range(cfg.num_parked_vehicles):
        _try(lambda i=i: _parked_vehicle(rng, streets, near_edges, i, duration), checker, accepted)
    for i in range(cfg.num_moving_vehicles):
        # Traffic that shares the ego's street (leading, following, oncoming) and traffic
        # anywhere near its route.
        role = TRAFFIC_ROLES[i % len(TRAFFIC_ROLES)]
        _try(
            lambda i=i, role=role: _moving_vehicle(
                rng, streets, near_edges, route, role, i, duration
            ),
            checker,
            accepted,
        )
    for i in range(cfg.num_cyclists):
        _try(lambda i=i: _cyclist(rng, streets, near_edges, i, duration), checker, accepted)
    for i in range(cfg.num_pedestrians):
        if i % 4 == 3:
            # Every fourth pedestrian crosses a street, where the ego waits when it does.
            make = lambda i=i: _crossing_pedestrian(rng, streets, near_edges, route, i, duration)  # noqa: E731
        else:
            make = lambda i=i: _pedestrian(rng, streets, near_edges, i, duration)  # noqa: E731
        _try(make, checker, accepted)
    return ScenePlan(ego=ego, agents=tuple(accepted))


def _try(make, checker: CollisionChecker, accepted: list[Agent], attempts: int = 25) -> None:
    for _ in range(attempts):
        agent = make()
        if not checker.collides(agent):
            checker.add(agent)
            accepted.append(agent)
            return


#: Where the ego starts along its route; the route's first metres are room for followers.
EGO_START_M = 45.0
#: The ego waits this far (path distance to the node centre) before an intersection.
STOP_BEFORE_NODE_M = 13.0
#: Roles of the moving vehicles, in turn: on the ego's street (ahead, behind, oncoming),
#: crossing the intersection the ego waits at, and anywhere near its route.
TRAFFIC_ROLES = (
    "lead", "follow", "oncoming", "cross", "oncoming", "cross", "random", "lead", "follow", "random",
)  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class _EgoRoute:
    """The ego's route (longer than what the ego drives) and its own motion on it."""

    centreline: Path
    lane: Path
    stop_s_m: float
    wait_s: float
    cruise_mps: float
    #: The intersection the ego waits at (x, y), its heading when it gets there (unit xy)
    #: and the time it stops; None when the ego stops between intersections.
    stop_node_m: NDArray[np.float64] | None
    stop_heading: NDArray[np.float64] | None
    stop_time_s: float


def _plan_ego(
    rng: np.random.Generator, streets: NDArray[np.float64], duration: float
) -> tuple[Agent, _EgoRoute]:
    n = len(streets)
    node = (int(rng.integers(1, n - 1)), int(rng.integers(1, n - 1)))
    heading = int(rng.integers(0, 4))
    cruise = float(rng.uniform(7.5, 9.5))
    # Mostly turns, so that even short scenes turn once they reach an intersection.
    corners = random_route(
        rng, streets, node, heading, 0.0, EGO_START_M + cruise * duration + 150.0, 0.2
    )
    centreline = filleted_path(corners, network.TURN_RADIUS_M)
    lane = centreline.offset(network.LANE_OFFSET_M)
    path = sub_path(lane, EGO_START_M)
    limits = SpeedLimits(cruise_mps=cruise, accel_mps2=1.6, decel_mps2=2.0, max_yaw_rate_rps=0.3)
    t, s, _ = speed_profile(path, limits, [], duration)
    wait = float(rng.uniform(2.5, 4.0))
    # Stop before the first intersection reached between 10 % and 70 % of the scene (like at
    # a red light, so that cross traffic passes), else at 35 % of the scene wherever it is.
    s_stop = float(np.interp(0.35 * duration, t, s))
    stop_node = stop_heading = None
    for i in range(1, len(corners)):
        d = np.hypot(path.x_m - corners[i, 0], path.y_m - corners[i, 1])
        closest = int(np.argmin(d))
        near = np.nonzero(d[: closest + 1] <= STOP_BEFORE_NODE_M)[0]
        if len(near) == 0 or closest == 0:
            continue
        s_candidate = float(path.s_m[near[0]])
        if s_candidate > s[-1]:
            break
        t_candidate = float(t[int(np.searchsorted(s, s_candidate))])
        if t_candidate > 0.7 * duration:
            break
        if t_candidate >= 0.1 * duration:
            s_stop = s_candidate
            stop_node = corners[i].copy()
            stop_heading = (corners[i] - corners[i - 1]) / np.hypot(*(corners[i] - corners[i - 1]))
            break
    t, s, v = speed_profile(path, limits, [(s_stop, wait)], duration)
    reached = np.nonzero(s >= s_stop - 0.05)[0]
    stop_time = float(t[reached[0]]) if len(reached) else duration
    ego = Agent(
        name="ego",
        category="ego",
        kind=KIND_VEHICLE,
        size_wlh_m=(EGO_WIDTH_M, EGO_LENGTH_M, 1.562),
        parked=False,
        path=path,
        t_s=t,
        s_m=s,
        v_mps=v,
        vanishes=False,
    )
    route = _EgoRoute(
        centreline=centreline,
        lane=lane,
        stop_s_m=EGO_START_M + s_stop,
        wait_s=wait,
        cruise_mps=cruise,
        stop_node_m=stop_node,
        stop_heading=stop_heading,
        stop_time_s=stop_time,
    )
    return ego, route


def _edges_near(ego: Agent, streets: NDArray[np.float64]) -> list[tuple[tuple[int, int], int]]:
    """Directed edges (node, heading) of the grid within ~1 block of the ego's route."""
    n = len(streets)
    lo, hi = streets[0], streets[-1]
    spacing = streets[1] - streets[0]
    xs = ego.path.x_m[ego.path.s_m <= float(ego.s_m[-1]) + 30.0]
    ys = ego.path.y_m[ego.path.s_m <= float(ego.s_m[-1]) + 30.0]
    out = []
    for i in range(n):
        for j in range(n):
            for d, (di, dj) in enumerate(((1, 0), (0, 1), (-1, 0), (0, -1))):
                a, b = (i + di, j + dj)
                if not (0 <= a < n and 0 <= b < n):
                    continue
                mx = lo + spacing * (i + 0.5 * di)
                my = lo + spacing * (j + 0.5 * dj)
                dist = np.min(np.hypot(xs - mx, ys - my))
                if dist < 0.5 * spacing + 25.0:
                    out.append(((i, j), d))
    assert out, "the ego route always lies on the grid"
    _ = hi
    return out


def _choose(rng: np.random.Generator, table, weight_index: int):
    w = np.array([row[weight_index] for row in table], dtype=np.float64)
    return table[int(rng.choice(len(table), p=w / w.sum()))]


def _jitter_size(rng: np.random.Generator, wlh: tuple[float, float, float], rel: float = 0.06):
    f = rng.uniform(1.0 - rel, 1.0 + rel, size=3)
    return (round(wlh[0] * f[0], 3), round(wlh[1] * f[1], 3), round(wlh[2] * f[2], 3))


def _moving_vehicle(
    rng: np.random.Generator,
    streets: NDArray[np.float64],
    near_edges: list[tuple[tuple[int, int], int]],
    route: _EgoRoute,
    role: str,
    index: int,
    duration: float,
) -> Agent:
    """A driving vehicle in one of the TRAFFIC_ROLES."""
    category, wlh, speed_range, _ = _choose(rng, _MOVING_CLASSES, 3)
    cruise = float(rng.uniform(*speed_range))
    stops: list[tuple[float, float]] = []
    vanishes = False
    # How many vehicles of the same role came before (queue position on the ego's lane).
    roles = TRAFFIC_ROLES
    rank = roles[: index % len(roles)].count(role) + (index // len(roles)) * roles.count(role)
    if role == "lead":
        start = EGO_START_M + 12.0 + 18.0 * rank + float(rng.uniform(0.0, 25.0))
        path = sub_path(route.lane, start)
        cruise = route.cruise_mps * float(rng.uniform(0.95, 1.2))
    elif role == "follow":
        start = EGO_START_M - 11.0 * (rank + 1) - float(rng.uniform(0.0, 4.0))
        path = sub_path(route.lane, max(0.0, start))
        cruise = route.cruise_mps * float(rng.uniform(0.9, 1.05))
        gap = 8.0 * (rank + 1) + float(rng.uniform(0.0, 2.0))
        wait = route.wait_s + float(rng.uniform(0.5, 1.0)) * (rank + 1)
        stops.append((route.stop_s_m - max(0.0, start) - gap, wait))
    elif role == "cross" and route.stop_node_m is not None and route.stop_heading is not None:
        centre = route.stop_node_m
        u = np.array([-route.stop_heading[1], route.stop_heading[0]])
        if rng.uniform() < 0.5:
            u = -u
        lo, hi = float(streets[0]), float(streets[-1])
        a = np.clip(centre - 150.0 * u, lo, hi)
        b = np.clip(centre + 150.0 * u, lo, hi)
        path = filleted_path(np.array([a, b]), network.TURN_RADIUS_M).offset(network.LANE_OFFSET_M)
        # Pass the intersection while the ego waits in front of it.
        t_pass = route.stop_time_s + float(rng.uniform(0.3, max(0.4, route.wait_s - 0.3)))
        start = float(np.hypot(*(centre - a))) - cruise * t_pass
        path = sub_path(path, max(0.0, start))
    elif role == "oncoming":
        opposite = reversed_path(route.centreline).offset(network.LANE_OFFSET_M)
        # Meet the ego around time tau: start where the ego will be then, plus the way the
        # oncoming vehicle covers until then.
        tau = float(rng.uniform(0.1, 0.9)) * duration
        ego_s_at_tau = EGO_START_M + min(tau, 0.35 * duration) * route.cruise_mps
        start_along_ego = ego_s_at_tau + cruise * tau
        start = opposite.length_m - start_along_ego
        path = sub_path(opposite, max(0.0, start))
    else:  # random, or cross when the ego does not wait at an intersection
        node, heading = near_edges[int(rng.integers(len(near_edges)))]
        vanishes = bool(rng.uniform() < 0.25)
        length = float(rng.uniform(30.0, 120.0)) if vanishes else cruise * duration + 80.0
        corners = random_route(rng, streets, node, heading, float(rng.uniform(0.0, 0.9)), length)
        path = filleted_path(corners, network.TURN_RADIUS_M).offset(network.LANE_OFFSET_M)
        if vanishes:
            path = _truncate(path, length)
        if rng.uniform() < 0.5:
            stops.append((float(rng.uniform(10.0, max(12.0, 0.6 * cruise * duration))), 2.5))
    limits = SpeedLimits(cruise_mps=cruise, accel_mps2=float(rng.uniform(1.2, 2.5)))
    t, s, v = speed_profile(path, limits, [st for st in stops if st[0] > 1.0], duration)
    kind = KIND_CYCLE if category == "vehicle.motorcycle" else KIND_VEHICLE
    return Agent(
        name=f"moving-{index}",
        category=category,
        kind=kind,
        size_wlh_m=_jitter_size(rng, wlh),
        parked=False,
        path=path,
        t_s=t,
        s_m=s,
        v_mps=v,
        vanishes=vanishes,
    )


def _cyclist(rng, streets, near_edges, index: int, duration: float) -> Agent:
    node, heading = near_edges[int(rng.integers(len(near_edges)))]
    cruise = float(rng.uniform(3.0, 6.0))
    corners = random_route(
        rng, streets, node, heading, float(rng.uniform(0.0, 0.9)), cruise * duration + 60.0
    )
    path = filleted_path(corners, network.TURN_RADIUS_M).offset(3.6)
    t, s, v = speed_profile(path, SpeedLimits(cruise_mps=cruise, accel_mps2=1.0), [], duration)
    return Agent(
        name=f"cyclist-{index}",
        category="vehicle.bicycle",
        kind=KIND_CYCLE,
        size_wlh_m=_jitter_size(rng, (0.65, 1.8, 1.75)),
        parked=False,
        path=path,
        t_s=t,
        s_m=s,
        v_mps=v,
        vanishes=False,
    )


def _parked_vehicle(rng, streets, near_edges, index: int, duration: float) -> Agent:
    category, wlh, _ = _choose(rng, _PARKED_CLASSES, 2)
    node, heading = near_edges[int(rng.integers(len(near_edges)))]
    spacing = float(streets[1] - streets[0])
    # Away from the intersections, where the parking lane ends.
    frac = float(rng.uniform(22.0, spacing - 22.0)) / spacing
    corners = random_route(rng, streets, node, heading, frac, 1.0)
    offset = network.PARKING_OFFSET_M
    if category == "vehicle.bicycle":
        offset = network.SIDEWALK_OFFSET_M + 0.8
    path = filleted_path(corners[:2], network.TURN_RADIUS_M).offset(offset)
    t = np.array([0.0, duration + 1.0])
    return Agent(
        name=f"parked-{index}",
        category=category,
        kind=KIND_CYCLE if category == "vehicle.bicycle" else KIND_VEHICLE,
        size_wlh_m=_jitter_size(rng, wlh),
        parked=True,
        path=path,
        t_s=t,
        s_m=np.zeros(2),
        v_mps=np.zeros(2),
        vanishes=False,
    )


def _walker(
    rng: np.random.Generator, path: Path, speed_mps: float, index: int, duration: float
) -> Agent:
    """A pedestrian walking ``path`` at a constant speed, standing still at its end."""
    t = np.arange(int(math.ceil(duration / 0.01)) + 1, dtype=np.float64) * 0.01
    s = np.minimum(speed_mps * t, path.length_m)
    v = np.where(s < path.length_m, speed_mps, 0.0)
    return Agent(
        name=f"pedestrian-{index}",
        category="human.pedestrian.adult",
        kind=KIND_PEDESTRIAN,
        size_wlh_m=_jitter_size(rng, (0.62, 0.68, 1.72), 0.08),
        parked=False,
        path=path,
        t_s=t,
        s_m=s,
        v_mps=v,
        vanishes=False,
    )


def _crossing_pedestrian(
    rng: np.random.Generator,
    streets: NDArray[np.float64],
    near_edges: list[tuple[tuple[int, int], int]],
    route: _EgoRoute,
    index: int,
    duration: float,
) -> Agent:
    """A pedestrian who walks along a sidewalk line straight across a street at a corner.

    At the intersection the ego waits at (while it waits) when there is one, else at a
    random intersection near the ego's route at a random time.
    """
    speed = float(rng.uniform(1.1, 1.6))
    if route.stop_node_m is not None:
        centre = route.stop_node_m
        t_cross = route.stop_time_s + float(rng.uniform(0.0, 0.5 * route.wait_s))
    else:
        (i, j), _ = near_edges[int(rng.integers(len(near_edges)))]
        centre = np.array([streets[i], streets[j]], dtype=np.float64)
        t_cross = float(rng.uniform(0.0, duration))
    sx, sy = (1.0 if rng.uniform() < 0.5 else -1.0), (1.0 if rng.uniform() < 0.5 else -1.0)
    along_x = rng.uniform() < 0.5  # cross the east-west street (walking along x = const)
    lateral = network.SIDEWALK_OFFSET_M + float(rng.uniform(-0.3, 0.5))
    # Start on the sidewalk, so far back that the road edge is reached at t_cross.
    back = network.ROAD_HALF_WIDTH_M + speed * t_cross
    ahead = network.ROAD_HALF_WIDTH_M + 40.0
    if along_x:
        a = centre + np.array([sx * lateral, sy * back])
        b = centre + np.array([sx * lateral, -sy * ahead])
    else:
        a = centre + np.array([sy * back, sx * lateral])
        b = centre + np.array([-sy * ahead, sx * lateral])
    # Stay on the sidewalks of the network (they end 10 m beyond the outer streets).
    edge = network.SIDEWALK_OUTER_M - 1.0
    a = np.clip(a, streets[0] - edge, streets[-1] + edge)
    b = np.clip(b, streets[0] - edge, streets[-1] + edge)
    return _walker(rng, filleted_path(np.array([a, b]), 1.5), speed, index, duration)


def _pedestrian(rng, streets, near_edges, index: int, duration: float) -> Agent:
    """A pedestrian walking around a block on its sidewalk (or standing on it)."""
    n = len(streets)
    (i, j), _ = near_edges[int(rng.integers(len(near_edges)))]
    i = min(max(i, 0), n - 2)
    j = min(max(j, 0), n - 2)
    inset = network.SIDEWALK_OFFSET_M + float(rng.uniform(-0.2, 0.8))
    x0, x1 = streets[i] + inset, streets[i + 1] - inset
    y0, y1 = streets[j] + inset, streets[j + 1] - inset
    loop = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    if rng.uniform() < 0.5:
        loop = loop[::-1]
    start = int(rng.integers(4))
    loop = np.roll(loop, -start, axis=0)
    frac = float(rng.uniform(0.05, 0.95))
    p0 = (1.0 - frac) * loop[0] + frac * loop[1]
    corners = np.concatenate([[p0], loop[1:], loop, loop[:1]], axis=0)
    path = filleted_path(corners, 1.5)
    standing = rng.uniform() < 0.3
    cruise = 0.0 if standing else float(rng.uniform(0.9, 1.7))
    return _walker(rng, path, cruise, index, duration)


def _truncate(path: Path, length_m: float) -> Path:
    keep = path.s_m <= length_m
    return Path(
        x_m=path.x_m[keep],
        y_m=path.y_m[keep],
        yaw_rad=path.yaw_rad[keep],
        s_m=path.s_m[keep],
        curvature_per_m=path.curvature_per_m[keep],
    )
