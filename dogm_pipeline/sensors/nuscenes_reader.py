"""The nuScenes reader: scenes, LiDAR sweeps with poses, keyframe boxes and cameras.

Everything goes through the official nuscenes-devkit (``NuScenes``); this module adds checks
that turn a bad dataroot into one clear error and returns the plain records of
:mod:`dogm_pipeline.sensors.records`.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from pyquaternion import Quaternion

from dogm_pipeline.errors import DataRootError
from dogm_pipeline.sensors.layout import CAMERA_CHANNELS, LIDAR_CHANNEL, TABLES, VISIBILITY_LEVELS
from dogm_pipeline.sensors.records import (
    BoxAnnotation,
    CameraFrame,
    Keyframe,
    LidarSweep,
    SceneRecord,
)
from dogm_pipeline.sensors.splits import scene_split
from dogm_pipeline.sensors.table_checks import (
    checked_rotation,
    checked_vector,
    dangling_reference_message,
    data_path,
    unparsable_table,
)

log = logging.getLogger(__name__)

LidarRate = Literal["auto", "sweeps", "keyframes"]


def transform_matrix(translation: Any, rotation_wxyz: Any) -> NDArray[np.float64]:
    """(4, 4) float64 homogeneous transform from a nuScenes translation and quaternion."""
    out = np.eye(4)
    out[:3, :3] = Quaternion(rotation_wxyz).rotation_matrix
    out[:3, 3] = np.asarray(translation, dtype=np.float64)
    return out


def check_dataroot(dataroot: Path, version: str) -> Path:
    """The version folder of a dataroot, after checking that every table exists and parses.

    Raises:
        DataRootError: naming the missing folder or the missing/unreadable table.
    """
    if dataroot.exists() and not dataroot.is_dir():
        raise DataRootError(
            f"dataroot {dataroot} is a file, not a folder; point the command at a nuScenes "
            "folder (the one holding v1.0-*/, samples/, maps/)"
        )
    if not dataroot.is_dir():
        raise DataRootError(
            f"dataroot {dataroot} does not exist; point the command at a nuScenes folder "
            "(the one holding v1.0-*/, samples/, maps/)"
        )
    table_root = dataroot / version
    if not table_root.is_dir():
        found = sorted(p.name for p in dataroot.glob("v1.0-*") if p.is_dir())
        hint = f"versions found there: {', '.join(found)}" if found else "no v1.0-* folder found"
        raise DataRootError(
            f"version {version!r} not found: {table_root} is missing ({hint}); pass --version"
        )
    for table in TABLES:
        path = table_root / f"{table}.json"
        if not path.is_file():
            raise DataRootError(f"table {path} is missing; the dataroot is incomplete")
    return table_root


@dataclass(frozen=True, kw_only=True)
class SceneInfo:
    """Counts of one scene for ``dogm info``."""

    name: str
    split: str
    keyframes: int
    lidar_sweeps: int
    lidar_files_present: int
    annotations: dict[str, int]


class NuScenesReader:
    """Read scenes of one nuScenes version through the devkit.

    Args:
        dataroot: the folder holding ``<version>/``, ``samples/``, ``sweeps/``, ``maps/``.
        version: e.g. ``v1.0-trainval``, ``v1.0-mini``, ``v1.0-synthetic``.
        verbose: let the devkit print its loading messages.

    Raises:
        DataRootError: bad dataroot, unknown version, missing or unreadable table.
    """

    def __init__(self, dataroot: Path | str, version: str, *, verbose: bool = False) -> None:
        from nuscenes.nuscenes import NuScenes

        self.dataroot = Path(dataroot).expanduser().resolve()
        self.version = version
        table_root = check_dataroot(self.dataroot, version)
        sink = io.StringIO()
        try:
            with contextlib.redirect_stdout(sink if not verbose else None):  # type: ignore[type-var]
                self.nusc = NuScenes(version=version, dataroot=str(self.dataroot), verbose=verbose)
        except json.JSONDecodeError as exc:
            bad = unparsable_table(table_root)
            what = (
                f"table {table_root / bad[0]}.json is not valid JSON ({bad[1]})"
                if bad
                else (f"a table under {table_root} is not valid JSON ({exc})")
            )
            raise DataRootError(f"{what}; it is truncated or damaged, re-extract it") from exc
        except KeyError as exc:
            token = str(exc.args[0]) if exc.args else ""
            raise DataRootError(dangling_reference_message(table_root, token)) from exc
        except (AssertionError, FileNotFoundError, OSError) as exc:
            raise DataRootError(
                f"the devkit could not load {table_root}: {exc!r}; check that the dataroot is "
                "a complete nuScenes extract (tables, maps/)"
            ) from exc
        self._table_root = table_root
        self._scenes: dict[str, dict[str, Any]] = {}
        #: scene name -> the tokens of every scene record with that name, when more than one
        self._duplicates: dict[str, list[str]] = {}
        for rec in self.nusc.scene:
            if rec["name"] in self._scenes:
                first = self._scenes[rec["name"]]["token"]
                self._duplicates.setdefault(rec["name"], [first]).append(rec["token"])
            else:
                self._scenes[rec["name"]] = rec
        self._warned_keyframes_only = False

    def _get(self, table: str, token: str) -> dict[str, Any]:
        """The record ``token`` of ``table``; a dangling link names the records that use it."""
        try:
            return self.nusc.get(table, token)  # type: ignore[no-any-return]
        except KeyError:
            raise DataRootError(
                dangling_reference_message(self._table_root, token, table)
            ) from None

    # ----------------------------------------------------------------------------- scenes
    def scene_names(self) -> list[str]:
        """Scene names in the order of the scene table (a repeated name once)."""
        return list(self._scenes)

    def _scene_record(self, name: str) -> dict[str, Any]:
        if name in self._duplicates:
            tokens = " and ".join(self._duplicates[name])
            raise DataRootError(
                f"scene name {name!r} is used by the scene records {tokens} in "
                f"{self._table_root / 'scene.json'}; scene names name the store's groups and "
                "must be unique: rename one"
            )
        try:
            return self._scenes[name]
        except KeyError:
            some = ", ".join(self.scene_names()[:5])
            raise DataRootError(
                f"scene {name!r} is not in {self.version} (scenes: {some}...); see `dogm info`"
            ) from None

    def split_of_scene(self, name: str) -> str:
        """The split (train/val/mini_train/mini_val/test) of a scene; see splits.py."""
        self._scene_record(name)
        return scene_split(self.version, name)

    def sample_tokens(self, name: str) -> list[str]:
        """Keyframe (sample) tokens of a scene in time order, from the tables alone."""
        rec = self._scene_record(name)
        tokens: list[str] = []
        token, last_us = rec["first_sample_token"], None
        while token:
            if token in tokens:
                raise DataRootError(
                    f"scene {name}: sample {token} comes twice along the next links; the "
                    "sample table loops, fix sample.json"
                )
            sample = self._get("sample", token)
            stamp = int(sample["timestamp"])
            if last_us is not None and stamp <= last_us:
                raise DataRootError(
                    f"scene {name}: sample {token} has timestamp {stamp}, not after the one "
                    f"before it ({tokens[-1]}, {last_us}); keyframes must be in time order, "
                    "fix sample.json"
                )
            tokens.append(token)
            token, last_us = sample["next"], stamp
        return tokens

    def scene(self, name: str, *, lidar_rate: LidarRate = "auto") -> SceneRecord:
        """A scene's keyframes (with boxes) and the LiDAR records for the filter.

        Args:
            name: scene name, e.g. ``scene-0916``.
            lidar_rate: ``"sweeps"``: every 20 Hz LIDAR_TOP record, all files required;
                ``"keyframes"``: 2 Hz keyframes only; ``"auto"``: sweeps where every sweep
                file is present, else keyframes (said once per reader in the log).

        Raises:
            DataRootError: unknown scene, or ``"sweeps"`` with a sweep file missing.
        """
        if lidar_rate not in ("auto", "sweeps", "keyframes"):
            raise ValueError(f"lidar_rate must be auto, sweeps or keyframes, got {lidar_rate!r}")
        rec = self._scene_record(name)
        log_rec = self._get("log", rec["log_token"])
        keyframes = tuple(self._keyframe(tok) for tok in self.sample_tokens(name))
        all_lidar = self._lidar_chain(keyframes[0].lidar.token)
        missing = [sw for sw in all_lidar if not sw.path.is_file()]
        chosen: str
        if lidar_rate == "keyframes":
            lidar, chosen = tuple(kf.lidar for kf in keyframes), "keyframes"
        elif not missing:
            lidar, chosen = all_lidar, "sweeps"
        elif lidar_rate == "sweeps":
            first = missing[0]
            raise DataRootError(
                f"scene {name}: {len(missing)} of {len(all_lidar)} LIDAR_TOP files are missing, "
                f"the first {first.path} (sample_data {first.token}); restore sweeps/ or use "
                "--lidar-rate keyframes"
            )
        else:
            lidar, chosen = tuple(kf.lidar for kf in keyframes), "keyframes"
            if not self._warned_keyframes_only:
                log.warning(
                    "%d of %d LIDAR_TOP sweep files are missing under %s (first: %s); "
                    "filtering keyframes only (2 Hz)",
                    len(missing),
                    len(all_lidar),
                    self.dataroot,
                    missing[0].path.name,
                )
                self._warned_keyframes_only = True
        return SceneRecord(
            name=name,
            token=rec["token"],
            log_location=log_rec["location"],
            keyframes=keyframes,
            lidar=lidar,
            lidar_rate=chosen,
        )

    # ------------------------------------------------------------------------------ lidar
    def _transform(self, table: str, token: str) -> NDArray[np.float64]:
        """(4, 4) transform of an ``ego_pose`` or ``calibrated_sensor`` record, checked."""
        rec = self._get(table, token)
        rotation = checked_rotation(table, token, rec.get("rotation"))
        return transform_matrix(
            checked_vector(table, token, "translation", rec.get("translation"), 3), rotation
        )

    def _lidar_sweep(self, sd: dict[str, Any]) -> LidarSweep:
        return LidarSweep(
            token=sd["token"],
            timestamp_us=int(sd["timestamp"]),
            is_key_frame=bool(sd["is_key_frame"]),
            sample_token=sd["sample_token"],
            path=data_path(self.dataroot, "sample_data", sd["token"], sd["filename"]),
            world_from_ego=self._transform("ego_pose", sd["ego_pose_token"]),
            ego_from_lidar=self._transform("calibrated_sensor", sd["calibrated_sensor_token"]),
        )

    def _lidar_chain(self, keyframe_sd_token: str) -> tuple[LidarSweep, ...]:
        """Every LIDAR_TOP record of the scene in time order, walking prev/next links."""
        sd = self._get("sample_data", keyframe_sd_token)
        seen = {sd["token"]}
        while sd["prev"]:
            sd = self._get("sample_data", sd["prev"])
            if sd["token"] in seen:
                raise DataRootError(
                    f"sample_data {sd['token']} comes twice along the prev links of LIDAR_TOP; "
                    "the sample_data table loops, fix sample_data.json"
                )
            seen.add(sd["token"])
        chain: list[LidarSweep] = []
        while True:
            sweep = self._lidar_sweep(sd)
            if chain and sweep.timestamp_us <= chain[-1].timestamp_us:
                raise DataRootError(
                    f"sample_data {sweep.token} (LIDAR_TOP) has timestamp {sweep.timestamp_us}, "
                    f"not after the record before it ({chain[-1].token}, "
                    f"{chain[-1].timestamp_us}); fix sample_data.json"
                )
            chain.append(sweep)
            if not sd["next"]:
                break
            sd = self._get("sample_data", sd["next"])
        return tuple(chain)

    # ------------------------------------------------------------------------------ boxes
    def _box(self, ann: dict[str, Any]) -> BoxAnnotation:
        table, token = "sample_annotation", ann["token"]
        inst = self._get("instance", ann["instance_token"])
        category = self._get("category", inst["category_token"])["name"]
        rotation = checked_rotation(table, token, ann.get("rotation"))
        center = checked_vector(table, token, "translation", ann.get("translation"), 3)
        size = checked_vector(table, token, "size", ann.get("size"), 3)
        if (size <= 0).any():
            raise DataRootError(
                f"{table} {token}: size {ann['size']!r} must be 3 positive lengths in metres "
                f"(w, l, h); fix the record in {table}.json"
            )
        try:  # the devkit follows the prev / next links of the annotation
            velocity = np.asarray(self.nusc.box_velocity(token), dtype=np.float64)[:2]
        except KeyError as exc:
            missing = str(exc.args[0]) if exc.args else ""
            raise DataRootError(
                dangling_reference_message(self._table_root, missing, table)
            ) from None
        return BoxAnnotation(
            token=token,
            sample_token=ann["sample_token"],
            instance_token=ann["instance_token"],
            category_name=category,
            center_world_m=center,
            size_wlh_m=size,
            yaw_world_rad=float(Quaternion(rotation).yaw_pitch_roll[0]),
            rotation_wxyz=rotation,
            velocity_world_mps=velocity,
            num_lidar_pts=int(ann["num_lidar_pts"]),
            attribute_names=tuple(
                self._get("attribute", t)["name"] for t in ann["attribute_tokens"]
            ),
            visibility_level=self._visibility_level(ann),
        )

    def _visibility_level(self, ann: dict[str, Any]) -> int:
        """The annotation's visibility level 1-4 from its ``visibility`` record (0: none)."""
        token = ann.get("visibility_token")
        if not token:
            return 0
        level = str(self._get("visibility", token).get("level", ""))
        if level not in VISIBILITY_LEVELS:
            raise DataRootError(
                f"visibility {token}: level {level!r} is none of nuScenes' "
                f"{sorted(VISIBILITY_LEVELS)}; fix the record in visibility.json"
            )
        return VISIBILITY_LEVELS[level]

    def _keyframe(self, sample_token: str) -> Keyframe:
        sample = self._get("sample", sample_token)
        if LIDAR_CHANNEL not in sample["data"]:
            raise DataRootError(f"sample {sample_token} has no {LIDAR_CHANNEL} record")
        lidar = self._lidar_sweep(self._get("sample_data", sample["data"][LIDAR_CHANNEL]))
        boxes = tuple(self._box(self._get("sample_annotation", tok)) for tok in sample["anns"])
        return Keyframe(
            sample_token=sample_token,
            timestamp_us=int(sample["timestamp"]),
            lidar=lidar,
            boxes=boxes,
        )

    # ---------------------------------------------------------------------------- cameras
    def _camera_frame(self, sd: dict[str, Any]) -> CameraFrame:
        calib = self._get("calibrated_sensor", sd["calibrated_sensor_token"])
        channel = self._get("sensor", calib["sensor_token"])["channel"]
        return CameraFrame(
            token=sd["token"],
            channel=channel,
            timestamp_us=int(sd["timestamp"]),
            is_key_frame=bool(sd["is_key_frame"]),
            path=data_path(self.dataroot, "sample_data", sd["token"], sd["filename"]),
            intrinsics=np.asarray(calib["camera_intrinsic"], dtype=np.float64),
            ego_from_camera=self._transform("calibrated_sensor", sd["calibrated_sensor_token"]),
            world_from_ego=self._transform("ego_pose", sd["ego_pose_token"]),
            width_px=int(sd["width"]),
            height_px=int(sd["height"]),
        )

    def cameras(self, sample_token: str) -> tuple[CameraFrame, ...]:
        """The keyframe images of the six cameras of a sample, in CAMERA_CHANNELS order."""
        sample = self._get("sample", sample_token)
        return tuple(
            self._camera_frame(self._get("sample_data", sample["data"][ch]))
            for ch in CAMERA_CHANNELS
            if ch in sample["data"]
        )

    def load_image(self, frame: CameraFrame) -> NDArray[np.uint8]:
        """(H, W, 3) uint8 RGB image of a camera frame.

        Raises:
            SensorDataError: the JPEG is missing or cannot be decoded.
        """
        import cv2

        from dogm_pipeline.errors import SensorDataError

        where = f"image {frame.path} (sample_data {frame.token})"
        if not frame.path.is_file():
            raise SensorDataError(f"{where} is missing; restore it")
        data = frame.path.read_bytes()
        # a JPEG ends with its EOI marker; OpenCV decodes a cut one with a warning only,
        # grey below the cut
        if frame.path.suffix.lower() in (".jpg", ".jpeg") and not data.rstrip(b"\0").endswith(
            b"\xff\xd9"
        ):
            raise SensorDataError(
                f"{where} is truncated ({len(data)} bytes, no end-of-image marker); re-extract it"
            )
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if image is None:
            raise SensorDataError(f"{where} is unreadable (not an image); re-extract it")
        if image.shape[:2] != (frame.height_px, frame.width_px):
            raise SensorDataError(
                f"{where} is {image.shape[1]} x {image.shape[0]} px, its record says "
                f"{frame.width_px} x {frame.height_px}; re-extract it"
            )
        return np.ascontiguousarray(image[:, :, ::-1])

    # ------------------------------------------------------------------------------- info
    def scene_info(self, name: str) -> SceneInfo:
        """Counts of a scene: keyframes, LiDAR records and files present, boxes per class."""
        tokens = self.sample_tokens(name)
        first = self._get("sample", tokens[0])
        chain = self._lidar_chain(first["data"][LIDAR_CHANNEL])
        counts: Counter[str] = Counter()
        for tok in tokens:
            for ann_tok in self._get("sample", tok)["anns"]:
                ann = self._get("sample_annotation", ann_tok)
                inst = self._get("instance", ann["instance_token"])
                counts[self._get("category", inst["category_token"])["name"]] += 1
        return SceneInfo(
            name=name,
            split=self.split_of_scene(name),
            keyframes=len(tokens),
            lidar_sweeps=len(chain),
            lidar_files_present=sum(sw.path.is_file() for sw in chain),
            annotations=dict(sorted(counts.items())),
        )
