"""One window of a store as plain numpy arrays for drawing, and which windows to draw.

A :class:`WindowView` holds what the panels need and nothing of the store's layout: the
store's arrays are read through :mod:`dogm_pipeline.storage` (which owns zarr); the
predictor builds the same view from its own loader's tensors.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from data_schemas import v1
from dogm_pipeline.errors import ConfigError, StoreError
from dogm_pipeline.filter.config import FilterConfig
from dogm_pipeline.geometry import OUTPUT_GRID, FlatPose, GridSpec
from dogm_pipeline.render.bev_axes import EgoBox

_READ = ("inputs", "vehicle", "flow", "flow_valid", "instance", "instance_dynamic", "frame_pose")


@dataclass(frozen=True, kw_only=True)
class WindowView:
    """A window on the output grid (CONVENTIONS.md §2), in the frame of its present t.

    Attributes:
        inputs: (3, C, H, W) float32 DOGM inputs at t-2..t, channels ``v1.INPUT_CHANNELS``
            (unknown, dynamic, static, velocity_u, velocity_v in m/s along (col, row),
            semantics).
        vehicle: (5, H, W) float32 box coverage at t..t+4.
        flow: (4, 2, H, W) float32 backward flow of t+1..t+4, cells, (col, row):
            position at t+k-1 minus position at t+k.
        flow_valid: (4, H, W) bool.
        instance: (5, H, W) int instance ids at t..t+4, 0 = none.
        instance_dynamic: (K,) bool per instance id.
        frame_pose: (7, 3) float64 flat world pose (x_m, y_m, yaw_rad) of the ego at t-2..t+4.
        index: window index in the store.
        scene: scene name.
        window_in_scene: the window's number in its scene.
        split: the scene's split.
        ego: the ego footprint.
        grid: the output grid.
    """

    inputs: NDArray[np.float32] = field(repr=False)
    vehicle: NDArray[np.float32] = field(repr=False)
    flow: NDArray[np.float32] = field(repr=False)
    flow_valid: NDArray[np.bool_] = field(repr=False)
    instance: NDArray[np.int64] = field(repr=False)
    instance_dynamic: NDArray[np.bool_] = field(repr=False)
    frame_pose: NDArray[np.float64] = field(repr=False)
    index: int
    scene: str
    window_in_scene: int
    split: str
    ego: EgoBox
    grid: GridSpec = OUTPUT_GRID

    @property
    def label(self) -> str:
        """``<scene> window <k> (store window <i>, <split>)``."""
        return (
            f"{self.scene} window {self.window_in_scene} (store window {self.index}, {self.split})"
        )

    @property
    def stem(self) -> str:
        """A file-name stem: ``<scene>_w<k>``."""
        return f"{self.scene}_w{self.window_in_scene:03d}"

    def channel(self, name: str) -> NDArray[np.float32]:
        """(3, H, W) input channel ``name`` at t-2..t."""
        return self.inputs[:, v1.INPUT_CHANNELS.index(name)]

    def ego_pose(self, frame: int) -> FlatPose:
        """Pose of the ego at window frame ``frame`` (0 = t-2) in the window's frame (t)."""
        p, t = self.frame_pose[frame], self.frame_pose[v1.PRESENT_INDEX]
        world = FlatPose(x_m=float(p[0]), y_m=float(p[1]), yaw_rad=float(p[2]))
        present = FlatPose(x_m=float(t[0]), y_m=float(t[1]), yaw_rad=float(t[2]))
        return world.relative_to(present)


def ego_box_of_store(store: v1.Store) -> EgoBox:
    """The ego footprint of the filter config the store was made with."""
    try:
        filter_config = FilterConfig.from_dict(store.attributes.config["filter"])
    except (KeyError, TypeError, ConfigError) as exc:
        raise StoreError(
            f"store {store.path}: no readable filter config in its attributes ({exc}); "
            "preprocess it again with this release"
        ) from None
    return EgoBox.from_sensor_config(filter_config.sensor)


def scene_of_window(store: v1.Store, index: int) -> v1.SceneEntry:
    """The scene entry that holds store window ``index``; ConfigError when none does."""
    for scene in store.attributes.scenes:
        if scene.window_start <= index < scene.window_stop:
            return scene
    raise ConfigError(
        f"window {index} is not in store {store.path} (it has {store.attributes.counts.windows})"
    )


def select_windows(
    store: v1.Store,
    *,
    scene: str | None = None,
    window: int | None = None,
    all_windows: bool = False,
) -> list[int]:
    """Store window indices to draw.

    Args:
        store: the opened store.
        scene: a scene name; ``window`` then counts within the scene. None: the whole store.
        window: one window (default 0); exclusive with ``all_windows``.
        all_windows: every window of the scene (or of the store).

    Raises:
        ConfigError: an unknown scene, a window out of range, or both window and all.
    """
    if window is not None and all_windows:
        raise ConfigError("give --window K or --all, not both")
    scenes = store.attributes.scenes
    if scene is not None:
        match = [s for s in scenes if s.name == scene]
        if not match:
            names = ", ".join(s.name for s in scenes)
            raise ConfigError(f"scene {scene!r} is not in store {store.path} (it has {names})")
        start, stop = match[0].window_start, match[0].window_stop
    else:
        start, stop = 0, store.attributes.counts.windows
    if stop <= start:
        raise ConfigError(f"store {store.path} has no windows" + (f" in {scene}" if scene else ""))
    if all_windows:
        return list(range(start, stop))
    k = 0 if window is None else window
    if not 0 <= k < stop - start:
        where = f"scene {scene}" if scene else f"store {store.path}"
        raise ConfigError(f"window {k} is out of range: {where} has windows 0..{stop - start - 1}")
    return [start + k]


def read_window_view(store: v1.Store, index: int) -> WindowView:
    """Window ``index`` of an opened store.

    Raises:
        StoreError: the window is not complete (its scene was not committed).
    """
    from dogm_pipeline.storage import read_window_arrays

    scene = scene_of_window(store, index)
    flags = read_window_arrays(store.path, index, ["window_complete"])
    if not bool(flags["window_complete"]):
        raise StoreError(
            f"window {index} of store {store.path} is not complete; finish it with dogm preprocess"
        )
    arrays = read_window_arrays(store.path, index, _READ)
    return WindowView(
        inputs=arrays["inputs"].astype(np.float32),
        vehicle=arrays["vehicle"].astype(np.float32),
        flow=arrays["flow"].astype(np.float32),
        flow_valid=arrays["flow_valid"].astype(bool),
        instance=arrays["instance"].astype(np.int64),
        instance_dynamic=arrays["instance_dynamic"].astype(bool),
        frame_pose=arrays["frame_pose"].astype(np.float64),
        index=index,
        scene=scene.name,
        window_in_scene=index - scene.window_start,
        split=scene.split,
        ego=ego_box_of_store(store),
    )
