"""nuScenes table records: tokens, the fixed vocabularies and the record builders.

Field names and order follow the nuScenes schema (v1.0); tokens are 32 hex digits, made
deterministically from the seed and the record's name.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.sensors.layout import TABLES
from dogm_pipeline.synthetic import rig

Record = dict[str, Any]


def make_token(*parts: object) -> str:
    """32 hex digits from the parts (md5 of their '/'-joined text), like nuScenes tokens."""
    return hashlib.md5("/".join(str(p) for p in parts).encode()).hexdigest()


#: nuScenes' 23 object categories with their lidarseg indices.
CATEGORIES: tuple[tuple[str, int, str], ...] = (
    ("human.pedestrian.adult", 2, "Adult subcategory."),
    ("human.pedestrian.child", 3, "Child subcategory."),
    ("human.pedestrian.construction_worker", 4, "Construction worker"),
    ("human.pedestrian.personal_mobility", 5, "A small electric or self-propelled vehicle."),
    ("human.pedestrian.police_officer", 6, "Police officer."),
    ("human.pedestrian.stroller", 7, "Strollers."),
    ("human.pedestrian.wheelchair", 8, "Wheelchairs."),
    ("movable_object.barrier", 9, "Temporary road barrier."),
    ("movable_object.debris", 10, "Movable object left on the driveable surface."),
    ("movable_object.pushable_pullable", 11, "Objects that a pedestrian may push or pull."),
    ("movable_object.trafficcone", 12, "All types of traffic cone."),
    ("static_object.bicycle_rack", 13, "Area or device intended to park bicycles."),
    ("vehicle.bicycle", 14, "Human or electric powered 2-wheeled vehicle."),
    ("vehicle.bus.bendy", 15, "Bendy bus subcategory."),
    ("vehicle.bus.rigid", 16, "Rigid bus subcategory."),
    ("vehicle.car", 17, "Vehicle designed primarily for personal use."),
    ("vehicle.construction", 18, "Vehicles primarily designed for construction."),
    ("vehicle.emergency.ambulance", 19, "All types of ambulances."),
    ("vehicle.emergency.police", 20, "All types of police vehicles."),
    ("vehicle.motorcycle", 21, "Gasoline or electric powered 2-wheeled vehicle."),
    ("vehicle.trailer", 22, "Any vehicle trailer, both for trucks, cars and bikes."),
    ("vehicle.truck", 23, "Vehicles primarily designed to haul cargo."),
    ("animal", 1, "All animals."),
)

#: nuScenes' attributes with their official tokens.
ATTRIBUTES: tuple[tuple[str, str, str], ...] = (
    ("vehicle.moving", "cb5118da1ab342aa947717dc53544259", "Vehicle is moving."),
    (
        "vehicle.stopped",
        "c3246a1e22a14fcb878aa61e69ae3329",
        "Vehicle, with a driver/rider in/on it, is currently stationary but has an intent to move.",
    ),
    (
        "vehicle.parked",
        "58aa28b1c2a54dc88e169808c07331e3",
        "Vehicle is stationary (usually for longer duration) with no immediate intent to move.",
    ),
    ("cycle.with_rider", "a14936d865eb4216b396adae8cb3939c", "There is a rider on the bicycle."),
    (
        "cycle.without_rider",
        "5a655f9751944309a277276b8f473452",
        "There is NO rider on the bicycle or motorcycle.",
    ),
    (
        "pedestrian.sitting_lying_down",
        "03aa62109bf043afafdea7d875dd4f43",
        "The human is sitting or lying down.",
    ),
    ("pedestrian.standing", "4d8821270b4a47e3a8a300cbec48188e", "The human is standing."),
    ("pedestrian.moving", "ab83627ff28b465b85c427162dec722f", "The human is moving."),
)
ATTRIBUTE_TOKENS: dict[str, str] = {name: token for name, token, _ in ATTRIBUTES}

#: nuScenes' visibility levels: token, level, lower bound of the visible fraction.
VISIBILITIES: tuple[tuple[str, str, float], ...] = (
    ("1", "v0-40", 0.0),
    ("2", "v40-60", 0.4),
    ("3", "v60-80", 0.6),
    ("4", "v80-100", 0.8),
)


def category_token(name: str) -> str:
    return make_token("category", name)


def visibility_token(visible_fraction: float) -> str:
    """Token of the visibility level of a visible fraction in [0, 1]."""
    token = VISIBILITIES[0][0]
    for tok, _, lower in VISIBILITIES:
        if visible_fraction >= lower:
            token = tok
    return token


def vocabulary_tables() -> dict[str, list[Record]]:
    """The category, attribute, visibility and sensor tables (the same for every world)."""
    return {
        "category": [
            {"token": category_token(n), "name": n, "description": d, "index": i}
            for n, i, d in CATEGORIES
        ],
        "attribute": [{"token": t, "name": n, "description": d} for n, t, d in ATTRIBUTES],
        "visibility": [
            {
                "description": f"visibility of whole object is between {lvl[1:].replace('-', ' and ')}%",
                "token": tok,
                "level": lvl,
            }
            for tok, lvl, _ in VISIBILITIES
        ],
        "sensor": [
            {"token": rig.SENSOR_TOKENS[s.channel], "channel": s.channel, "modality": s.modality}
            for s in (*rig.CAMERAS, rig.LIDAR_TOP)
        ],
    }


def calibrated_sensor_record(
    token: str, sensor: rig.SensorCalibration, camera_scale: float
) -> Record:
    intrinsic: list[list[float]] = []
    if sensor.modality == "camera":
        intrinsic = [[float(v) for v in row] for row in sensor.intrinsic_scaled(camera_scale)]
    return {
        "token": token,
        "sensor_token": rig.SENSOR_TOKENS[sensor.channel],
        "translation": list(sensor.translation_m),
        "rotation": list(sensor.rotation_wxyz),
        "camera_intrinsic": intrinsic,
    }


def quaternion_wxyz(rotation: NDArray[np.float64]) -> list[float]:
    """(w, x, y, z) unit quaternion (w >= 0) of a (3, 3) rotation matrix."""
    m = np.asarray(rotation, dtype=np.float64)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2.0
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2.0
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2.0
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    n = math.sqrt(sum(v * v for v in q))
    sign = -1.0 if q[0] < 0.0 else 1.0
    return [sign * v / n for v in q]


def yaw_quaternion_wxyz(yaw_rad: float) -> list[float]:
    """(w, x, y, z) of a rotation by ``yaw_rad`` about +z."""
    return [math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad)]


def ego_pose_record(token: str, timestamp_us: int, world_from_ego: NDArray[np.float64]) -> Record:
    return {
        "token": token,
        "timestamp": int(timestamp_us),
        "rotation": quaternion_wxyz(world_from_ego[:3, :3]),
        "translation": [float(v) for v in world_from_ego[:3, 3]],
    }


def link_chain(records: list[Record]) -> None:
    """Set prev/next of records that form one time-ordered chain."""
    for i, rec in enumerate(records):
        rec["prev"] = records[i - 1]["token"] if i > 0 else ""
        rec["next"] = records[i + 1]["token"] if i + 1 < len(records) else ""


def write_tables(table_dir: Path, tables: dict[str, list[Record]]) -> None:
    """Write every table as ``<name>.json`` (deterministic text)."""
    table_dir.mkdir(parents=True, exist_ok=True)
    for name in TABLES:
        text = json.dumps(tables[name], indent=1, ensure_ascii=True)
        (table_dir / f"{name}.json").write_text(text + "\n", encoding="utf-8")
