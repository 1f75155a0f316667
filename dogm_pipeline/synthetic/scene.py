"""Simulate one scene: LiDAR sweeps, camera images, its table records and its truth arrays."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.synthetic import rig
from dogm_pipeline.synthetic.agents import KIND_CYCLE, KIND_PEDESTRIAN, Agent, ScenePlan
from dogm_pipeline.synthetic.camera import CATEGORY_RGB, MATERIAL_RGB, render_image
from dogm_pipeline.synthetic.config import SynthConfig
from dogm_pipeline.synthetic.ground import ground_height_m, world_from_ego_on_ground
from dogm_pipeline.synthetic.lidar import cast_sweep
from dogm_pipeline.synthetic.network import (
    MATERIAL_CLUTTER,
    MATERIAL_POLE,
    MATERIAL_VEGETATION,
    MATERIAL_WALL,
    StaticWorld,
)
from dogm_pipeline.synthetic.tables import (
    ATTRIBUTE_TOKENS,
    Record,
    category_token,
    ego_pose_record,
    link_chain,
    make_token,
    visibility_token,
    yaw_quaternion_wxyz,
)
from dogm_pipeline.synthetic.truth import TRUTH_DIR

#: Objects within this distance of the ego (xy) are annotated at a keyframe.
ANNOTATION_RANGE_M = 70.0
#: Speed below which an annotation gets the attribute vehicle.stopped / pedestrian.standing
#: (the devkit's attribute labels; not the dynamic threshold of CONVENTIONS.md §6).
ATTRIBUTE_MOVING_SPEED_MPS = 0.2
#: Time between the end of one scene and the start of the next.
SCENE_GAP_US = 60_000_000


@dataclass(frozen=True, kw_only=True)
class SceneIds:
    """Names and tokens a scene shares with its world."""

    seed: int
    index: int
    name: str
    token: str
    log_token: str
    logfile: str
    calibrated_sensor_tokens: dict[str, str]
    first_timestamp_us: int


@dataclass
class SceneOutput:
    """Table records and truth arrays of one scene (files are already written)."""

    records: dict[str, list[Record]] = field(default_factory=dict)
    truth: dict[str, NDArray] = field(default_factory=dict)


def simulate_scene(
    out_dir: Path, cfg: SynthConfig, world: StaticWorld, plan: ScenePlan, ids: SceneIds
) -> SceneOutput:
    """Write the sensor files of one scene under ``out_dir`` and return its records and truth."""
    agents = plan.agents
    num_sweeps = cfg.num_sweeps
    sweep_ts = ids.first_timestamp_us + rig.SWEEP_PERIOD_US * np.arange(num_sweeps, dtype=np.int64)
    sweep_t = (sweep_ts - ids.first_timestamp_us) / 1e6
    pose, vel, yaw_rate, present = _agent_states(agents, sweep_t)
    size_wlh = np.array([a.size_wlh_m for a in agents], dtype=np.float64).reshape(-1, 3)
    center_z = (
        ground_height_m(world.ground_params, pose[..., 0], pose[..., 1]) + 0.5 * size_wlh[:, 2]
    )
    ego_flat, ego_vel, _, _ = plan.ego.state(sweep_t)

    static_boxes10 = np.zeros((len(world.static_boxes), 10))
    static_boxes10[:, 0:2] = world.static_boxes[:, 0:2]
    static_boxes10[:, 2] = world.static_z_m
    static_boxes10[:, 3] = world.static_boxes[:, 2]
    static_boxes10[:, 4:7] = world.static_boxes[:, 3:6]
    static_intensity = np.select(
        [
            world.static_material == MATERIAL_POLE,
            world.static_material == MATERIAL_WALL,
            world.static_material == MATERIAL_VEGETATION,
            world.static_material == MATERIAL_CLUTTER,
        ],
        [110.0, 35.0, 25.0, 70.0],
        45.0,
    )
    static_porosity = np.where(
        world.static_material == MATERIAL_VEGETATION, cfg.vegetation_extinction_per_m, 0.0
    )
    agent_intensity = np.array(
        [60.0 + 60.0 * _unit_hash(ids.seed, ids.name, a.name) for a in agents]
    ).reshape(-1)
    static_radius = 0.5 * np.hypot(world.static_boxes[:, 3], world.static_boxes[:, 4])

    scene_token = ids.token
    sample_tokens = [make_token(ids.seed, ids.name, "sample", k) for k in range(cfg.num_keyframes)]
    instance_tokens = [make_token(ids.seed, ids.name, "instance", a.name) for a in agents]
    out = SceneOutput(
        records={
            "sample": [],
            "sample_data": [],
            "ego_pose": [],
            "sample_annotation": [],
            "instance": [],
        }
    )
    lidar_records: list[Record] = []
    ann_by_agent: list[list[Record]] = [[] for _ in agents]
    ego_from_lidar = rig.LIDAR_TOP.ego_from_sensor()
    firing_dt_s = rig.firing_time_offset_us() / 1e6
    points_per_sweep = np.zeros(num_sweeps, dtype=np.int64)
    for i in range(num_sweeps):
        is_key = i % rig.KEYFRAME_EVERY_SWEEPS == 0
        steps_flat = plan.ego.state(sweep_t[i] + firing_dt_s)[0]
        world_from_lidar_steps = world_from_ego_on_ground(world.ground_params, steps_flat) @ (
            ego_from_lidar
        )
        world_from_ego_ref = world_from_ego_on_ground(world.ground_params, ego_flat[i])[0]
        lidar_from_world_ref = _rigid_inverse(world_from_ego_ref @ ego_from_lidar)
        dyn_idx = np.nonzero(present[i])[0]
        dyn = np.zeros((len(dyn_idx), 10))
        dyn[:, 0:2] = pose[i, dyn_idx, 0:2]
        dyn[:, 2] = center_z[i, dyn_idx]
        dyn[:, 3] = pose[i, dyn_idx, 2]
        dyn[:, 4] = size_wlh[dyn_idx, 1]
        dyn[:, 5] = size_wlh[dyn_idx, 0]
        dyn[:, 6] = size_wlh[dyn_idx, 2]
        dyn[:, 7:9] = vel[i, dyn_idx]
        dyn[:, 9] = yaw_rate[i, dyn_idx]
        near = (
            np.hypot(
                world.static_boxes[:, 0] - ego_flat[i, 0], world.static_boxes[:, 1] - ego_flat[i, 1]
            )
            - static_radius
            < rig.LIDAR_MAX_RANGE_M + 5.0
        )
        boxes = np.concatenate([dyn, static_boxes10[near]], axis=0)
        intensity = np.concatenate([agent_intensity[dyn_idx], static_intensity[near]])
        porosity = np.concatenate([np.zeros(len(dyn_idx)), static_porosity[near]])
        returns = cast_sweep(
            world_from_lidar_steps=world_from_lidar_steps,
            lidar_from_world_ref=lidar_from_world_ref,
            step_dt_s=firing_dt_s,
            boxes=boxes,
            box_intensity=intensity,
            ground_params=world.ground_params,
            rng=np.random.default_rng([cfg.seed, 2, ids.index, i]),
            range_noise_m=cfg.lidar_range_noise_m,
            dropout=cfg.lidar_dropout,
            box_porosity_per_m=porosity,
            dropout_run_beams=cfg.lidar_dropout_run_beams,
            reflection_fraction=cfg.lidar_reflection_fraction,
            reflection_max_m=cfg.lidar_reflection_max_m,
            reflection_max_cos=cfg.lidar_reflection_max_cos,
        )
        points_per_sweep[i] = len(returns.points_lidar)
        folder = "samples" if is_key else "sweeps"
        ts = int(sweep_ts[i])
        filename = f"{folder}/LIDAR_TOP/{ids.logfile}__LIDAR_TOP__{ts}.pcd.bin"
        path = out_dir / filename
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(returns.points_lidar.tobytes())
        token = make_token(ids.seed, ids.name, "LIDAR_TOP", ts)
        key_index = int(math.ceil(i / rig.KEYFRAME_EVERY_SWEEPS))
        lidar_records.append(
            _sample_data_record(
                token,
                sample_tokens[key_index],
                ids.calibrated_sensor_tokens["LIDAR_TOP"],
                ts,
                "pcd",
                is_key,
                0,
                0,
                filename,
            )
        )
        out.records["ego_pose"].append(ego_pose_record(token, ts, world_from_ego_ref))
        if not is_key:
            continue
        k = i // rig.KEYFRAME_EVERY_SWEEPS
        out.records["sample"].append(
            {
                "token": sample_tokens[k],
                "timestamp": ts,
                "prev": "",
                "next": "",
                "scene_token": scene_token,
            }
        )
        for j, m in enumerate(dyn_idx):
            distance = math.hypot(pose[i, m, 0] - ego_flat[i, 0], pose[i, m, 1] - ego_flat[i, 1])
            if distance > ANNOTATION_RANGE_M:
                continue
            expected = int(returns.expected_rays[j])
            visible = float(returns.visible_rays[j]) / expected if expected else 0.0
            # The returns of this object; a moving object's returns trail its box (they were
            # fired up to 50 ms before the sweep timestamp), as in real sweeps.
            num_pts = int(np.count_nonzero(returns.hit == j))
            agent = agents[m]
            speed = float(np.hypot(*vel[i, m]))
            ann_by_agent[m].append(
                {
                    "token": make_token(ids.seed, ids.name, "annotation", agent.name, k),
                    "sample_token": sample_tokens[k],
                    "instance_token": instance_tokens[m],
                    "visibility_token": visibility_token(visible),
                    "attribute_tokens": [ATTRIBUTE_TOKENS[_attribute(agent, speed)]],
                    "translation": [
                        float(pose[i, m, 0]),
                        float(pose[i, m, 1]),
                        float(center_z[i, m]),
                    ],
                    "size": [float(v) for v in size_wlh[m]],
                    "rotation": yaw_quaternion_wxyz(float(pose[i, m, 2])),
                    "prev": "",
                    "next": "",
                    "num_lidar_pts": int(num_pts),
                    "num_radar_pts": 0,
                }
            )
    link_chain(lidar_records)
    link_chain(out.records["sample"])
    out.records["sample_data"].extend(lidar_records)
    for m, anns in enumerate(ann_by_agent):
        if not anns:
            continue
        link_chain(anns)
        out.records["sample_annotation"].extend(anns)
        out.records["instance"].append(
            {
                "token": instance_tokens[m],
                "category_token": category_token(agents[m].category),
                "nbr_annotations": len(anns),
                "first_annotation_token": anns[0]["token"],
                "last_annotation_token": anns[-1]["token"],
            }
        )
    if cfg.cameras:
        _simulate_cameras(out_dir, cfg, world, plan, ids, sweep_ts, sample_tokens, out)

    first_present = np.argmax(present, axis=0)
    out.truth = {
        "sweep_timestamps_us": sweep_ts.astype(np.int64),
        "sweep_is_keyframe": (np.arange(num_sweeps) % rig.KEYFRAME_EVERY_SWEEPS) == 0,
        "ego_pose": _wrap_yaw(ego_flat),
        "ego_velocity_mps": ego_vel.astype(np.float64),
        "object_instance_token": np.array(instance_tokens, dtype="<U32"),
        "object_category": np.array([a.category for a in agents], dtype="<U40"),
        "object_size_wlh_m": size_wlh,
        "object_pose": _wrap_yaw(pose),
        "object_z_m": center_z[first_present, np.arange(len(agents))].astype(np.float64),
        "object_center_z_m": center_z,
        "object_velocity_mps": vel,
        "object_yaw_rate_rps": yaw_rate,
        "object_present": present,
        "object_parked": np.array([a.parked for a in agents], dtype=bool),
        "object_annotated": np.array([bool(a) for a in ann_by_agent], dtype=bool),
        "static_boxes": world.static_boxes.copy(),
        "static_z_m": world.static_z_m.copy(),
        "static_material": world.static_material.copy(),
        "ground_params": world.ground_params.copy(),
        "street_coords_m": world.street_coords_m.copy(),
        "lidar_points_per_sweep": points_per_sweep,
    }
    out.records["scene"] = [
        {
            "token": scene_token,
            "log_token": ids.log_token,
            "nbr_samples": cfg.num_keyframes,
            "first_sample_token": sample_tokens[0],
            "last_sample_token": sample_tokens[-1],
            "name": ids.name,
            "description": _description(cfg, plan, ids),
        }
    ]
    return out


def _simulate_cameras(
    out_dir: Path,
    cfg: SynthConfig,
    world: StaticWorld,
    plan: ScenePlan,
    ids: SceneIds,
    sweep_ts: NDArray[np.int64],
    sample_tokens: list[str],
    out: SceneOutput,
) -> None:
    agents = plan.agents
    size_wlh = np.array([a.size_wlh_m for a in agents], dtype=np.float64).reshape(-1, 3)
    rgb_objects = np.array([CATEGORY_RGB[a.category] for a in agents], dtype=np.float64)
    rgb_static = np.array([MATERIAL_RGB[int(m)] for m in world.static_material], dtype=np.float64)
    static7 = np.zeros((len(world.static_boxes), 7))
    static7[:, 0:2] = world.static_boxes[:, 0:2]
    static7[:, 2] = world.static_z_m
    static7[:, 3] = world.static_boxes[:, 2]
    static7[:, 4:7] = world.static_boxes[:, 3:6]
    key_ts = sweep_ts[:: rig.KEYFRAME_EVERY_SWEEPS]
    width, height = cfg.image_size_px
    t0 = ids.first_timestamp_us
    for cam in rig.CAMERAS:
        intrinsic = cam.intrinsic_scaled(cfg.camera_scale)
        ego_from_cam = cam.ego_from_sensor()
        n_frames = int((sweep_ts[-1] - t0 - cam.trigger_offset_us) * 12 // 1_000_000) + 1
        cam_ts = (
            t0 + cam.trigger_offset_us + np.round(np.arange(n_frames) * 1e6 / 12.0).astype(np.int64)
        )
        cam_t = (cam_ts - t0) / 1e6
        key_frame_of = {int(np.argmin(np.abs(cam_ts - kt))): k for k, kt in enumerate(key_ts)}
        pose, _, _, present = _agent_states(agents, cam_t)
        center_z = ground_height_m(world.ground_params, pose[..., 0], pose[..., 1]) + (
            0.5 * size_wlh[:, 2]
        )
        ego_flat = plan.ego.state(cam_t)[0]
        world_from_ego = world_from_ego_on_ground(world.ground_params, ego_flat)
        records: list[Record] = []
        for f in range(n_frames):
            idx = np.nonzero(present[f])[0]
            dyn = np.zeros((len(idx), 7))
            dyn[:, 0:2] = pose[f, idx, 0:2]
            dyn[:, 2] = center_z[f, idx]
            dyn[:, 3] = pose[f, idx, 2]
            dyn[:, 4] = size_wlh[idx, 1]
            dyn[:, 5] = size_wlh[idx, 0]
            dyn[:, 6] = size_wlh[idx, 2]
            image, instance = render_image(
                intrinsic=intrinsic,
                world_from_cam=world_from_ego[f] @ ego_from_cam,
                image_size_px=(width, height),
                boxes=np.concatenate([dyn, static7], axis=0),
                box_rgb=np.concatenate([rgb_objects[idx], rgb_static], axis=0),
                box_material=np.concatenate(
                    [np.full(len(idx), -1, dtype=np.int64), world.static_material.astype(np.int64)]
                ),
                ground_params=world.ground_params,
                street_coords_m=world.street_coords_m,
            )
            ts = int(cam_ts[f])
            is_key = f in key_frame_of
            if is_key:
                sample_token = sample_tokens[key_frame_of[f]]
            else:
                k = int(np.searchsorted(key_ts, ts, side="left"))
                sample_token = sample_tokens[min(k, len(sample_tokens) - 1)]
            folder = "samples" if is_key else "sweeps"
            filename = f"{folder}/{cam.channel}/{ids.logfile}__{cam.channel}__{ts}.jpg"
            ok, jpeg = cv2.imencode(
                ".jpg", image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, cfg.jpeg_quality]
            )
            assert ok, "OpenCV encodes any uint8 image"
            path = out_dir / filename
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(jpeg.tobytes())
            token = make_token(ids.seed, ids.name, cam.channel, ts)
            if is_key and cfg.instance_masks:
                _write_mask(out_dir, ids, token, instance, idx, len(agents))
            records.append(
                _sample_data_record(
                    token,
                    sample_token,
                    ids.calibrated_sensor_tokens[cam.channel],
                    ts,
                    "jpg",
                    is_key,
                    width,
                    height,
                    filename,
                )
            )
            out.records["ego_pose"].append(ego_pose_record(token, ts, world_from_ego[f]))
        link_chain(records)
        out.records["sample_data"].extend(records)


def _write_mask(
    out_dir: Path,
    ids: SceneIds,
    token: str,
    instance: NDArray[np.int32],
    object_idx: NDArray[np.int64],
    num_objects: int,
) -> None:
    """uint16 PNG: 0 sky, 1 ground, 2 + m object m, 2 + M + s static box s."""
    mask = np.where(instance == -2, 0, 1).astype(np.int64)
    is_box = instance >= 0
    lookup = np.concatenate([object_idx, [0]]).astype(np.int64)
    is_obj = is_box & (instance < len(object_idx))
    mask[is_obj] = 2 + lookup[instance[is_obj]]
    is_static = is_box & ~is_obj
    mask[is_static] = 2 + num_objects + instance[is_static] - len(object_idx)
    path = out_dir / TRUTH_DIR / f"{ids.name}_masks" / f"{token}.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, png = cv2.imencode(".png", mask.astype(np.uint16))
    assert ok, "OpenCV encodes any uint16 image"
    path.write_bytes(png.tobytes())


def _agent_states(agents: tuple[Agent, ...], t_s: NDArray[np.float64]):
    """Stacked states of every agent: pose (N, M, 3), vel (N, M, 2), yaw rate (N, M), present."""
    n, m = len(t_s), len(agents)
    pose = np.zeros((n, m, 3))
    vel = np.zeros((n, m, 2))
    yaw_rate = np.zeros((n, m))
    present = np.zeros((n, m), dtype=bool)
    for j, agent in enumerate(agents):
        pose[:, j], vel[:, j], yaw_rate[:, j], present[:, j] = agent.state(t_s)
    return pose, vel, yaw_rate, present


def _sample_data_record(
    token: str,
    sample_token: str,
    calibrated_sensor_token: str,
    timestamp_us: int,
    fileformat: str,
    is_key_frame: bool,
    width: int,
    height: int,
    filename: str,
) -> Record:
    return {
        "token": token,
        "sample_token": sample_token,
        "ego_pose_token": token,
        "calibrated_sensor_token": calibrated_sensor_token,
        "timestamp": int(timestamp_us),
        "fileformat": fileformat,
        "is_key_frame": bool(is_key_frame),
        "height": int(height),
        "width": int(width),
        "filename": filename,
        "prev": "",
        "next": "",
    }


def _wrap_yaw(flat_pose: NDArray[np.float64]) -> NDArray[np.float64]:
    """Copy of (..., 3) (x, y, yaw) poses with yaw wrapped into (-pi, pi] (NaN stays NaN)."""
    out = np.array(flat_pose, dtype=np.float64)
    out[..., 2] = np.arctan2(np.sin(out[..., 2]), np.cos(out[..., 2]))
    return out


def _rigid_inverse(transform: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse of a (4, 4) rigid transform."""
    out = np.eye(4)
    out[:3, :3] = transform[:3, :3].T
    out[:3, 3] = -transform[:3, :3].T @ transform[:3, 3]
    return out


def _attribute(agent: Agent, speed_mps: float) -> str:
    moving = speed_mps > ATTRIBUTE_MOVING_SPEED_MPS
    if agent.kind == KIND_PEDESTRIAN:
        return "pedestrian.moving" if moving else "pedestrian.standing"
    if agent.kind == KIND_CYCLE:
        return "cycle.without_rider" if agent.parked else "cycle.with_rider"
    if agent.parked:
        return "vehicle.parked"
    return "vehicle.moving" if moving else "vehicle.stopped"


def _unit_hash(*parts: object) -> float:
    return int(make_token(*parts)[:8], 16) / float(0xFFFFFFFF)


def _description(cfg: SynthConfig, plan: ScenePlan, ids: SceneIds) -> str:
    counts: dict[str, int] = {}
    for a in plan.agents:
        key = a.category if not a.parked else f"parked {a.category}"
        counts[key] = counts.get(key, 0) + 1
    parts = ", ".join(f"{n} {c}" for c, n in sorted(counts.items()))
    return (
        f"Synthetic street grid (seed {cfg.seed}, scene {ids.index + 1}): ego drives, stops and "
        f"turns; {parts}"
    )
