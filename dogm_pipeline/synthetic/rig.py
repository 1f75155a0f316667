"""The nuScenes sensor rig, hard-coded: LIDAR_TOP (Velodyne HDL-32E) and the 6 cameras.

Extrinsics and intrinsics are nuScenes' published calibration of vehicle n015 (the values of
``calibrated_sensor.json`` in v1.0-trainval); quaternions are (w, x, y, z) ``ego_from_sensor``,
translations metres in the ego frame (x forward, y left, z up, origin at the rear axle on the
ground). Intrinsics are for 1600 x 900 images.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pyquaternion import Quaternion


@dataclass(frozen=True, kw_only=True)
class SensorCalibration:
    """One sensor of the rig (a ``calibrated_sensor`` record without tokens)."""

    channel: str
    modality: str
    translation_m: tuple[float, float, float]
    rotation_wxyz: tuple[float, float, float, float]
    #: (3, 3) intrinsic of a 1600 x 900 image; empty for the LiDAR.
    intrinsic_px: tuple[tuple[float, float, float], ...] = ()
    #: Camera trigger time relative to the LiDAR sweep timestamp (nuScenes syncs each camera
    #: to the LiDAR crossing the centre of its field of view), microseconds.
    trigger_offset_us: int = 0

    def ego_from_sensor(self) -> NDArray[np.float64]:
        """(4, 4) float64 homogeneous transform ego_from_sensor."""
        t = np.eye(4)
        t[:3, :3] = Quaternion(list(self.rotation_wxyz)).rotation_matrix
        t[:3, 3] = self.translation_m
        return t

    def intrinsic_scaled(self, scale: float) -> NDArray[np.float64]:
        """(3, 3) float64 intrinsic of an image scaled by ``scale``."""
        k = np.array(self.intrinsic_px, dtype=np.float64)
        k[:2, :] *= scale
        return k


LIDAR_TOP = SensorCalibration(
    channel="LIDAR_TOP",
    modality="lidar",
    translation_m=(0.943713, 0.0, 1.84023),
    rotation_wxyz=(
        0.7077955119163518,
        -0.006492242056004365,
        0.010646214713995808,
        -0.7063073142877817,
    ),
)

#: The 6 cameras in nuScenes' clockwise order.
CAMERAS: tuple[SensorCalibration, ...] = (
    SensorCalibration(
        channel="CAM_FRONT",
        modality="camera",
        translation_m=(1.70079118954, 0.0159456324149, 1.51095763913),
        rotation_wxyz=(
            0.4998015430569128,
            -0.5030316162024876,
            0.4997798114386805,
            -0.49737083824542755,
        ),
        intrinsic_px=(
            (1266.417203046554, 0.0, 816.2670197447984),
            (0.0, 1266.417203046554, 491.50706579294757),
            (0.0, 0.0, 1.0),
        ),
        trigger_offset_us=-35_000,
    ),
    SensorCalibration(
        channel="CAM_FRONT_RIGHT",
        modality="camera",
        translation_m=(1.5508477543, -0.493404796419, 1.49574800619),
        rotation_wxyz=(
            0.2060347966337182,
            -0.2026940577919598,
            0.6824507824531167,
            -0.6713610884174485,
        ),
        intrinsic_px=(
            (1260.8474446004698, 0.0, 807.968244525554),
            (0.0, 1260.8474446004698, 495.3344268742088),
            (0.0, 0.0, 1.0),
        ),
        trigger_offset_us=-27_200,
    ),
    SensorCalibration(
        channel="CAM_BACK_RIGHT",
        modality="camera",
        translation_m=(1.0148780988, -0.480568219723, 1.56239545128),
        rotation_wxyz=(
            0.12280980120078765,
            -0.132400842670559,
            -0.7004305821388234,
            0.690496031265798,
        ),
        intrinsic_px=(
            (1259.5137405846733, 0.0, 807.2529053838625),
            (0.0, 1259.5137405846733, 501.19579884916527),
            (0.0, 0.0, 1.0),
        ),
        trigger_offset_us=-19_700,
    ),
    SensorCalibration(
        channel="CAM_BACK",
        modality="camera",
        translation_m=(0.0283260309358, 0.00345136761476, 1.57910346144),
        rotation_wxyz=(
            0.5037872666382278,
            -0.49740249788611096,
            -0.4941850223835201,
            0.5045496097725578,
        ),
        intrinsic_px=(
            (809.2209905677063, 0.0, 829.2196003259838),
            (0.0, 809.2209905677063, 481.77842384512485),
            (0.0, 0.0, 1.0),
        ),
        trigger_offset_us=-9_800,
    ),
    SensorCalibration(
        channel="CAM_BACK_LEFT",
        modality="camera",
        translation_m=(1.03569100218, 0.484795032713, 1.59097014818),
        rotation_wxyz=(
            0.6924185592174665,
            -0.7031619420114925,
            -0.11648342771943819,
            0.11203317912370753,
        ),
        intrinsic_px=(
            (1256.7414812095406, 0.0, 792.1125740759628),
            (0.0, 1256.7414812095406, 492.7757465151356),
            (0.0, 0.0, 1.0),
        ),
        trigger_offset_us=0,
    ),
    SensorCalibration(
        channel="CAM_FRONT_LEFT",
        modality="camera",
        translation_m=(1.52387798135, 0.494631336551, 1.50932822144),
        rotation_wxyz=(
            0.6757265034669446,
            -0.6736266522251881,
            0.21214015046209478,
            -0.21122827103904068,
        ),
        intrinsic_px=(
            (1272.5979470598488, 0.0, 826.6154927353808),
            (0.0, 1272.5979470598488, 479.75165386361925),
            (0.0, 0.0, 1.0),
        ),
        trigger_offset_us=-42_400,
    ),
)

#: Official sensor tokens of nuScenes' ``sensor`` table (shared by every log).
SENSOR_TOKENS: dict[str, str] = {
    "CAM_FRONT": "725903f5b62f56118f4094b46a4470d8",
    "CAM_BACK": "ce89d4f3050b5892b33b3d328c5e82a3",
    "CAM_BACK_LEFT": "a89643a5de885c6486df2232dc954da2",
    "CAM_FRONT_LEFT": "ec4b5d41840a509984f7ec36419d4c09",
    "CAM_FRONT_RIGHT": "2f7ad058f1ac5557bf321c7543758f43",
    "CAM_BACK_RIGHT": "ca7dba2ec9f95951bbe67246f7f2c3f7",
    "LIDAR_TOP": "dc8b396651c05aedbb9cdaae573bb567",
}

# --- HDL-32E --------------------------------------------------------------------------------
NUM_BEAMS = 32
#: Beam elevations in radians, ascending; ring k of a point is the beam index k (nuScenes' ring
#: 0 is the lowest beam, -30.67 deg).
BEAM_ELEVATION_RAD: NDArray[np.float64] = np.radians(np.linspace(-30.67, 10.67, NUM_BEAMS))
#: Azimuth steps per revolution (nuScenes sweeps hold 1080-1090 firings per beam).
AZIMUTH_STEPS = 1084
LIDAR_MAX_RANGE_M = 70.0
LIDAR_MIN_RANGE_M = 0.5
LIDAR_RATE_HZ = 20
SWEEP_PERIOD_US = 50_000
KEYFRAME_EVERY_SWEEPS = 10
#: Firing azimuth of step j in the LiDAR frame (x right, y forward), CCW from +x: the head
#: starts at the ego's left (lidar -x) and turns clockwise, ending at the sweep timestamp.
FIRST_AZIMUTH_RAD = math.pi

# --- cameras ------------------------------------------------------------------------------
CAMERA_PERIOD_US = 83_333  # 12 Hz
IMAGE_WIDTH_PX = 1600
IMAGE_HEIGHT_PX = 900

# --- ego body (Renault Zoe of nuScenes), ego frame ----------------------------------------------
EGO_LENGTH_M = 4.084
EGO_WIDTH_M = 1.730
EGO_HEIGHT_M = 1.562
#: Centre of the ego body box in the ego frame (rear axle at x = 0).
EGO_BODY_CENTER_X_M = 1.14


def firing_azimuth_rad() -> NDArray[np.float64]:
    """(AZIMUTH_STEPS,) float64: azimuth of each firing step, LiDAR frame, radians."""
    j = np.arange(AZIMUTH_STEPS, dtype=np.float64)
    return FIRST_AZIMUTH_RAD - 2.0 * math.pi * (j + 0.5) / AZIMUTH_STEPS


def firing_time_offset_us() -> NDArray[np.float64]:
    """(AZIMUTH_STEPS,) float64: firing time of each step minus the sweep timestamp (<= 0)."""
    j = np.arange(AZIMUTH_STEPS, dtype=np.float64)
    return -SWEEP_PERIOD_US + (j + 0.5) * SWEEP_PERIOD_US / AZIMUTH_STEPS
