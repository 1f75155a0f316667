"""The truth file of a scene, ``synthetic_truth/<scene_name>.npz``.

Arrays (T sweeps at 20 Hz, M objects, S static boxes; world frame, metres, radians, m/s):
    sweep_timestamps_us (T,) int64        every LIDAR_TOP sweep
    sweep_is_keyframe (T,) bool
    ego_pose (T, 3) float64               (x, y, yaw) of the ego at each sweep timestamp;
                                          every yaw here is wrapped into (-pi, pi]
    ego_velocity_mps (T, 2) float64
    object_instance_token (M,) str        instance token (also for objects never annotated)
    object_category (M,) str              nuScenes category name
    object_size_wlh_m (M, 3) float64      (width, length, height)
    object_pose (T, M, 3) float64         box centre (x, y) and yaw; NaN where absent
    object_z_m (M,) float64               box centre height at the first present sweep
    object_center_z_m (T, M) float64      box centre height at every sweep (ground follows)
    object_velocity_mps (T, M, 2) float64 world velocity; NaN where absent
    object_yaw_rate_rps (T, M) float64
    object_present (T, M) bool
    object_parked (M,) bool               never moves
    object_annotated (M,) bool            has at least one sample_annotation
    static_boxes (S, 6) float64           (x, y, yaw, length, width, height) of buildings,
                                          walls and poles; length along yaw
    static_z_m (S,) float64               box centre height (boxes are sunk into the ground)
    static_material (S,) int32            0 building, 1 wall, 2 pole
    ground_params (G, 4) float64          evaluate with ``ground.ground_height_m``
    street_coords_m (5,) float64          street centre lines (x and y of the square grid)
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

#: Folder of the truth files under a synthetic dataroot, one ``<scene>.npz`` per scene.
TRUTH_DIR = "synthetic_truth"

REQUIRED_ARRAYS = (
    "sweep_timestamps_us",
    "ego_pose",
    "object_instance_token",
    "object_category",
    "object_size_wlh_m",
    "object_pose",
    "object_z_m",
    "object_velocity_mps",
    "object_present",
    "object_parked",
    "static_boxes",
    "ground_params",
)


def write_npz_deterministic(path: Path, arrays: dict[str, NDArray]) -> None:
    """Like ``np.savez_compressed`` but byte-identical for identical arrays.

    numpy stamps every zip member with the wall-clock time; here every member gets the fixed
    DOS epoch, and members are written in the order of ``arrays``.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w") as zf:
        for name, value in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(value), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, buf.getvalue())


def check_truth(arrays: dict[str, NDArray]) -> None:
    """Raise ValueError naming the first required array that is missing or misshapen."""
    for name in REQUIRED_ARRAYS:
        if name not in arrays:
            raise ValueError(f"truth array {name!r} is missing")
    t = len(arrays["sweep_timestamps_us"])
    m = len(arrays["object_instance_token"])
    expected = {
        "ego_pose": (t, 3),
        "object_pose": (t, m, 3),
        "object_velocity_mps": (t, m, 2),
        "object_present": (t, m),
        "object_size_wlh_m": (m, 3),
        "object_category": (m,),
        "object_z_m": (m,),
        "object_parked": (m,),
    }
    for name, shape in expected.items():
        if arrays[name].shape != shape:
            raise ValueError(f"truth array {name!r} has shape {arrays[name].shape}, not {shape}")


def read_truth(dataroot: Path, scene_name: str) -> dict[str, NDArray]:
    """All arrays of ``dataroot/synthetic_truth/<scene_name>.npz`` (see the module docstring).

    Raises:
        FileNotFoundError: naming the file when the scene has no truth file.
    """
    path = Path(dataroot) / TRUTH_DIR / f"{scene_name}.npz"
    if not path.is_file():
        raise FileNotFoundError(f"no truth file {path}: is {dataroot} a synthetic world?")
    with np.load(path, allow_pickle=False) as f:
        return {name: f[name] for name in f.files}
