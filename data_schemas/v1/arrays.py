"""Every array of a schema-v1 store, declared once: name, dimensions, dtype, units, chunks, fill.

A store has two groups besides its root:
    ``scenes/<scene name>/``: per keyframe, the DOGM at full resolution in the filter's frame,
    the ground truth in the same frame, the grid poses, timestamps and sample tokens;
    ``windows/``: the training arrays, one window per chunk along ``window``.

Dimension names are shared across a group (xarray opens ``windows/`` as one Dataset): the
same name always has the same length. Sizes of ``None`` vary per store (``window``) or per
scene (``keyframe``, ``filter_row``...).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from data_schemas.v1.attributes import (
    GROUND_TRUTH_KEYS,
    OPTIONAL_ROOT_ATTRIBUTES,
    ROOT_ATTRIBUTES,
)
from data_schemas.v1.codecs import (
    BLOSC_LZ4,
    BLOSC_ZSTD1,
    BLOSC_ZSTD3,
    CHUNK_KEY_SEPARATOR,
    WRITER_CHOICES,
    CodecSpec,
)
from data_schemas.v1.layout import (
    COVARIANCE_FIELDS,
    FLOW_TIME_OFFSETS,
    FRAME_OFFSETS,
    FUTURE_FRAMES,
    GRID_CELLS,
    GRID_RESOLUTION_M,
    INPUT_CHANNEL_UNITS,
    INPUT_CHANNELS,
    INPUT_FRAMES,
    INPUT_TIME_OFFSETS,
    MAX_INSTANCES,
    POSE_FIELDS,
    PRESENT_INDEX,
    STATE_CHANNELS,
    TARGET_FRAMES,
    TARGET_TIME_OFFSETS,
    VECTOR_AXES,
    WINDOW_FRAMES,
)

#: Version of the store layout; bump (new subpackage v2/) on any change to this package.
SCHEMA_VERSION = "1"

WINDOWS_GROUP = "windows"
SCENES_GROUP = "scenes"


@dataclass(frozen=True, kw_only=True)
class DimensionSpec:
    """A named dimension; ``size`` None means it varies (per store or per scene)."""

    name: str
    size: int | None
    description: str


@dataclass(frozen=True, kw_only=True)
class ArraySpec:
    """One array of the store.

    Attributes:
        name: array name inside its group.
        group: ``windows`` or ``scenes/*`` (one group per scene).
        dims: dimension names, in order.
        dtype: numpy dtype name, or ``string`` (zarr v3 variable-length UTF-8).
        units: UCUM-like units string, ``1`` for dimensionless, ``""`` for labels.
        chunks: chunk length per dimension; ``None`` = the whole dimension.
        fill_value: value of never-written chunks.
        sentinel: what the fill value (or another special value) means.
        description: one line.
        compressor: the chunks' compressor (the serializer follows from ``dtype``, see
            :mod:`data_schemas.v1.codecs`).
        attributes: further array attributes every reader may rely on (e.g. channel names).
    """

    name: str
    group: str
    dims: tuple[str, ...]
    dtype: str
    units: str
    chunks: tuple[int | None, ...]
    fill_value: float | int | bool | str
    sentinel: str
    description: str
    compressor: CodecSpec = BLOSC_ZSTD3
    attributes: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if len(self.chunks) != len(self.dims):
            raise ValueError(f"{self.group}/{self.name}: chunks and dims differ in length")

    def chunk_shape(self, shape: tuple[int, ...]) -> tuple[int, ...]:
        """Concrete chunk shape for an array of ``shape``."""
        return tuple(
            s if c is None else min(c, max(s, 1)) for c, s in zip(self.chunks, shape, strict=True)
        )


WINDOW_DIMENSIONS: tuple[DimensionSpec, ...] = (
    DimensionSpec(name="window", size=None, description="window index; one chunk per window"),
    DimensionSpec(name="input_time", size=INPUT_FRAMES, description="input keyframes t-2, t-1, t"),
    DimensionSpec(
        name="input_channel",
        size=len(INPUT_CHANNELS),
        description="CONVENTIONS.md §3 input channels",
    ),
    DimensionSpec(name="target_time", size=TARGET_FRAMES, description="target keyframes t..t+4"),
    DimensionSpec(name="flow_time", size=FUTURE_FRAMES, description="flow steps t+1..t+4"),
    DimensionSpec(
        name="frame", size=WINDOW_FRAMES, description="all keyframes of the window, t-2..t+4"
    ),
    DimensionSpec(name="vector", size=len(VECTOR_AXES), description="grid axes (col, row)"),
    DimensionSpec(name="pose_field", size=len(POSE_FIELDS), description="x_m, y_m, yaw_rad"),
    DimensionSpec(name="instance_slot", size=MAX_INSTANCES, description="instance id; 0 = none"),
    DimensionSpec(name="row", size=GRID_CELLS, description="grid row, grows backward (-x)"),
    DimensionSpec(name="col", size=GRID_CELLS, description="grid col, grows right (-y)"),
)

SCENE_DIMENSIONS: tuple[DimensionSpec, ...] = (
    DimensionSpec(name="keyframe", size=None, description="keyframe index in the scene"),
    DimensionSpec(
        name="state", size=len(STATE_CHANNELS), description="free, static, dynamic, unknown"
    ),
    DimensionSpec(name="vector", size=len(VECTOR_AXES), description="filter grid axes (col, row)"),
    DimensionSpec(
        name="covariance", size=len(COVARIANCE_FIELDS), description="var_u, var_v, cov_uv"
    ),
    DimensionSpec(name="pose_field", size=len(POSE_FIELDS), description="x_m, y_m, yaw_rad"),
    DimensionSpec(name="scene_instance", size=None, description="scene instance id - 1"),
    DimensionSpec(name="filter_row", size=None, description="filter grid row"),
    DimensionSpec(name="filter_col", size=None, description="filter grid col"),
)

_W = WINDOWS_GROUP
_S = SCENES_GROUP + "/*"
_GRID = ("row", "col")
_FGRID = ("filter_row", "filter_col")

WINDOW_ARRAYS: tuple[ArraySpec, ...] = (
    ArraySpec(
        name="inputs",
        group=_W,
        dims=("window", "input_time", "input_channel", *_GRID),
        dtype="float16",
        units="1 | m/s (see channel_units)",
        chunks=(1, None, None, None, None),
        fill_value=0.0,
        sentinel="unwritten window: all 0 (never read: window_complete is false)",
        description="allo-centric DOGM inputs at t-2..t in the frame of t, CONVENTIONS.md §3 order; "
        "cells outside the filter grid: unknown = 1, others 0",
        compressor=BLOSC_LZ4,
        attributes=(
            ("channel_names", INPUT_CHANNELS),
            ("channel_units", INPUT_CHANNEL_UNITS),
            ("input_time_offsets", INPUT_TIME_OFFSETS),
        ),
    ),
    ArraySpec(
        name="vehicle",
        group=_W,
        dims=("window", "target_time", *_GRID),
        dtype="float16",
        units="1",
        chunks=(1, None, None, None),
        fill_value=0.0,
        sentinel="0 = no vehicle",
        description="vehicle box coverage of each cell at t..t+4, in [0, 1]; >= 0.5 is positive",
        attributes=(("target_time_offsets", TARGET_TIME_OFFSETS),),
    ),
    ArraySpec(
        name="flow",
        group=_W,
        dims=("window", "flow_time", "vector", *_GRID),
        dtype="float16",
        units="cells",
        chunks=(1, None, None, None, None),
        fill_value=0.0,
        sentinel="0 where flow_valid is false",
        description="backward flow F_{t+k}, k=1..4: position at t+k-1 minus position at t+k, "
        "grid axes (col, row), cells of the 240 grid",
        attributes=(("flow_time_offsets", FLOW_TIME_OFFSETS), ("vector_axes", VECTOR_AXES)),
    ),
    ArraySpec(
        name="flow_valid",
        group=_W,
        dims=("window", "flow_time", *_GRID),
        dtype="bool",
        units="1",
        chunks=(1, None, None, None),
        fill_value=False,
        sentinel="false = no flow (no vehicle at t+k, or its instance absent at t+k-1)",
        description="cells where flow is defined",
        attributes=(("flow_time_offsets", FLOW_TIME_OFFSETS), ("vector_axes", VECTOR_AXES)),
    ),
    ArraySpec(
        name="instance",
        group=_W,
        dims=("window", "target_time", *_GRID),
        dtype="int32",
        units="",
        chunks=(1, None, None, None),
        fill_value=0,
        sentinel="0 = no vehicle",
        description="per-window vehicle instance id of each positive cell (coverage >= 0.5) at t..t+4",
        attributes=(("target_time_offsets", TARGET_TIME_OFFSETS),),
    ),
    ArraySpec(
        name="instance_dynamic",
        group=_W,
        dims=("window", "instance_slot"),
        dtype="bool",
        units="1",
        chunks=(1, None),
        fill_value=False,
        sentinel="false for unused slots and slot 0",
        description="instance is dynamic: mean GT speed over t..t+4 >= the configured threshold",
    ),
    ArraySpec(
        name="instance_token",
        group=_W,
        dims=("window", "instance_slot"),
        dtype="string",
        units="",
        chunks=(1, None),
        fill_value="",
        sentinel="'' = unused slot (always slot 0)",
        description="nuScenes instance token of each slot",
    ),
    ArraySpec(
        name="sample_token",
        group=_W,
        dims=("window", "frame"),
        dtype="string",
        units="",
        chunks=(1, None),
        fill_value="",
        sentinel="'' = unwritten window",
        description="sample tokens of t-2..t+4",
        attributes=(("frame_offsets", FRAME_OFFSETS),),
    ),
    ArraySpec(
        name="timestamp_us",
        group=_W,
        dims=("window", "frame"),
        dtype="int64",
        units="us",
        chunks=(1, None),
        fill_value=0,
        sentinel="0 = unwritten window",
        description="keyframe timestamps of t-2..t+4",
        attributes=(("frame_offsets", FRAME_OFFSETS),),
    ),
    ArraySpec(
        name="frame_pose",
        group=_W,
        dims=("window", "frame", "pose_field"),
        dtype="float64",
        units="m | rad",
        chunks=(1, None, None),
        fill_value=0.0,
        sentinel="0 = unwritten window",
        description="flat world pose of the ego at t-2..t+4; frame 2 (t) is the window's frame",
        attributes=(("frame_offsets", FRAME_OFFSETS),),
    ),
    ArraySpec(
        name="scene_name",
        group=_W,
        dims=("window",),
        dtype="string",
        units="",
        chunks=(1,),
        fill_value="",
        sentinel="never empty: written when the store is created",
        description="scene of each window",
    ),
    ArraySpec(
        name="split",
        group=_W,
        dims=("window",),
        dtype="string",
        units="",
        chunks=(1,),
        fill_value="",
        sentinel="never empty: written when the store is created",
        description="split of the window's scene (train/val, mini_train/mini_val, ...)",
    ),
    ArraySpec(
        name="present_keyframe",
        group=_W,
        dims=("window",),
        dtype="int32",
        units="",
        chunks=(1,),
        fill_value=-1,
        sentinel="never -1: written when the store is created",
        description="index of keyframe t in its scene",
    ),
    ArraySpec(
        name="window_complete",
        group=_W,
        dims=("window",),
        dtype="bool",
        units="",
        chunks=(1,),
        fill_value=False,
        sentinel="false = window not (yet) written; only complete windows may be read",
        description="set last, after its scene committed",
    ),
)

SCENE_ARRAYS: tuple[ArraySpec, ...] = (
    ArraySpec(
        name="states",
        group=_S,
        dims=("keyframe", "state", *_FGRID),
        dtype="float16",
        units="1",
        chunks=(1, None, None, None),
        fill_value=0.0,
        sentinel="none (every keyframe written)",
        description="DOGM probabilities free, static, dynamic, unknown; sum to 1",
        compressor=BLOSC_ZSTD1,
    ),
    ArraySpec(
        name="velocity",
        group=_S,
        dims=("keyframe", "vector", *_FGRID),
        dtype="float16",
        units="m/s",
        chunks=(1, None, None, None),
        fill_value=0.0,
        sentinel="0 where not velocity_valid",
        description="DOGM velocity mean, world-referenced, filter grid axes (col, row)",
        compressor=BLOSC_ZSTD1,
    ),
    ArraySpec(
        name="velocity_cov",
        group=_S,
        dims=("keyframe", "covariance", *_FGRID),
        dtype="float16",
        units="m2/s2",
        chunks=(1, None, None, None),
        fill_value=0.0,
        sentinel="0 where not velocity_valid",
        description="DOGM velocity covariance var_u, var_v, cov_uv",
        compressor=BLOSC_ZSTD1,
    ),
    ArraySpec(
        name="velocity_valid",
        group=_S,
        dims=("keyframe", *_FGRID),
        dtype="bool",
        units="1",
        chunks=(1, None, None),
        fill_value=False,
        sentinel="false = no velocity estimate",
        description="cells with a velocity estimate",
        compressor=BLOSC_ZSTD1,
    ),
    ArraySpec(
        name="vehicle",
        group=_S,
        dims=("keyframe", *_FGRID),
        dtype="float16",
        units="1",
        chunks=(1, None, None),
        fill_value=0.0,
        sentinel="0 = no vehicle",
        description="GT vehicle box coverage on the filter grid",
    ),
    ArraySpec(
        name="instance",
        group=_S,
        dims=("keyframe", *_FGRID),
        dtype="int32",
        units="",
        chunks=(1, None, None),
        fill_value=0,
        sentinel="0 = no vehicle",
        description="scene instance id (index into instance_token + 1) of positive cells",
    ),
    ArraySpec(
        name="instance_token",
        group=_S,
        dims=("scene_instance",),
        dtype="string",
        units="",
        chunks=(None,),
        fill_value="",
        sentinel="none",
        description="nuScenes instance token of scene instance id i + 1",
    ),
    ArraySpec(
        name="grid_pose",
        group=_S,
        dims=("keyframe", "pose_field"),
        dtype="float64",
        units="m | rad",
        chunks=(None, None),
        fill_value=0.0,
        sentinel="none",
        description="world pose of the filter grid centre (yaw 0 for a world-aligned grid)",
    ),
    ArraySpec(
        name="ego_pose",
        group=_S,
        dims=("keyframe", "pose_field"),
        dtype="float64",
        units="m | rad",
        chunks=(None, None),
        fill_value=0.0,
        sentinel="none",
        description="flat world pose of the ego (LIDAR_TOP ego_pose) at each keyframe",
    ),
    ArraySpec(
        name="timestamp_us",
        group=_S,
        dims=("keyframe",),
        dtype="int64",
        units="us",
        chunks=(None,),
        fill_value=0,
        sentinel="none",
        description="keyframe timestamps",
    ),
    ArraySpec(
        name="sample_token",
        group=_S,
        dims=("keyframe",),
        dtype="string",
        units="",
        chunks=(None,),
        fill_value="",
        sentinel="none",
        description="keyframe sample tokens",
    ),
)

#: Attributes of a committed scene group.
SCENE_ATTRIBUTES: dict[str, str] = {
    "complete": "true; written when the scene is staged, the group is renamed into place last",
    "window_start": "first window index of the scene",
    "window_stop": "one past its last window index",
    "grid_size_cells": "filter grid size",
    "grid_resolution_m": "filter grid resolution",
    "lidar_rate": "'sweeps' or 'keyframes'",
    "num_lidar_sweeps": "LiDAR records filtered",
}
#: The optional attribute of a committed scene group with the CRC32 of its chunks.
CHECKSUM_ATTRIBUTE = "chunk_crc32"
#: Optional attributes of a committed scene group (absent from stores written before them).
OPTIONAL_SCENE_ATTRIBUTES: dict[str, str] = {
    CHECKSUM_ATTRIBUTE: "CRC32 (zlib) of every chunk file of the scene's windows and of its "
    "group when it committed: {'windows': {array: [crc per window]}, 'scene': {array: [crc per "
    "chunk, C order]}} (data_schemas/v1/integrity.py); absent: no checksums recorded",
}

#: Suffix of a scene group being written; never complete, removed on resume.
PARTIAL_SUFFIX = ".partial"


def all_arrays() -> tuple[ArraySpec, ...]:
    """Every array spec of the schema."""
    return WINDOW_ARRAYS + SCENE_ARRAYS


def window_array(name: str) -> ArraySpec:
    """The spec of ``windows/<name>``."""
    for spec in WINDOW_ARRAYS:
        if spec.name == name:
            return spec
    raise KeyError(f"windows/{name} is not an array of schema v{SCHEMA_VERSION}")


def scene_array(name: str) -> ArraySpec:
    """The spec of ``scenes/<scene>/<name>``."""
    for spec in SCENE_ARRAYS:
        if spec.name == name:
            return spec
    raise KeyError(f"scenes/*/{name} is not an array of schema v{SCHEMA_VERSION}")


def array_attributes(spec: ArraySpec) -> dict[str, Any]:
    """The attributes a writer gives the array of ``spec`` (JSON-ready)."""
    attrs: dict[str, Any] = {
        "units": spec.units,
        "description": spec.description,
        "sentinel": spec.sentinel,
    }
    attrs.update({k: list(v) if isinstance(v, tuple) else v for k, v in spec.attributes})
    return attrs


def _spec_as_dict(spec: ArraySpec) -> dict[str, Any]:
    return {
        "name": spec.name,
        "group": spec.group,
        "dims": list(spec.dims),
        "dtype": spec.dtype,
        "units": spec.units,
        "chunks": list(spec.chunks),
        "fill_value": spec.fill_value,
        "sentinel": spec.sentinel,
        "description": spec.description,
        "compressor": spec.compressor.metadata(spec.dtype),
        "attributes": array_attributes(spec),
    }


def schema_as_dict() -> dict[str, Any]:
    """The whole schema as JSON-ready data (the golden file of the tests)."""
    return {
        "schema_version": SCHEMA_VERSION,
        "window_frames": WINDOW_FRAMES,
        "present_index": PRESENT_INDEX,
        "grid_cells": GRID_CELLS,
        "grid_resolution_m": GRID_RESOLUTION_M,
        "max_instances": MAX_INSTANCES,
        "input_channels": list(INPUT_CHANNELS),
        "input_channel_units": list(INPUT_CHANNEL_UNITS),
        "state_channels": list(STATE_CHANNELS),
        "pose_fields": list(POSE_FIELDS),
        "covariance_fields": list(COVARIANCE_FIELDS),
        "chunk_key_separator": CHUNK_KEY_SEPARATOR,
        "writer_choice_compressor_settings": {
            k: [r.start, r.stop - 1] for k, r in WRITER_CHOICES.items()
        },
        "window_dimensions": [asdict(d) for d in WINDOW_DIMENSIONS],
        "scene_dimensions": [asdict(d) for d in SCENE_DIMENSIONS],
        "arrays": [_spec_as_dict(a) for a in all_arrays()],
        "root_attributes": dict(ROOT_ATTRIBUTES),
        "optional_root_attributes": dict(OPTIONAL_ROOT_ATTRIBUTES),
        "ground_truth_keys": list(GROUND_TRUTH_KEYS),
        "scene_attributes": dict(SCENE_ATTRIBUTES),
        "optional_scene_attributes": dict(OPTIONAL_SCENE_ATTRIBUTES),
        "partial_suffix": PARTIAL_SUFFIX,
    }
