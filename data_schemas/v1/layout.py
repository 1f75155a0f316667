"""The window and grid format of schema v1 (CONVENTIONS.md §1-§4): the single owner.

Every other module takes the window length, the present index, the grid and the channel order
from here; none repeats them as literals.
"""

from __future__ import annotations

#: Keyframes (nuScenes samples) are 2 Hz: the nominal time between two keyframes of a window.
KEYFRAME_PERIOD_US = 500_000

#: Keyframes per window: t-2 .. t+4.
WINDOW_FRAMES = 7
#: Index of the present keyframe t in a window.
PRESENT_INDEX = 2
#: Input keyframes t-2 .. t.
INPUT_FRAMES = PRESENT_INDEX + 1
#: Target keyframes t .. t+4 (the present and the future).
TARGET_FRAMES = WINDOW_FRAMES - PRESENT_INDEX
#: Future keyframes t+1 .. t+4, i.e. the flow steps.
FUTURE_FRAMES = TARGET_FRAMES - 1

#: Offsets of the window's keyframes from t, in keyframes.
FRAME_OFFSETS: tuple[int, ...] = tuple(range(-PRESENT_INDEX, WINDOW_FRAMES - PRESENT_INDEX))
INPUT_TIME_OFFSETS: tuple[int, ...] = FRAME_OFFSETS[:INPUT_FRAMES]
TARGET_TIME_OFFSETS: tuple[int, ...] = FRAME_OFFSETS[PRESENT_INDEX:]
FLOW_TIME_OFFSETS: tuple[int, ...] = FRAME_OFFSETS[PRESENT_INDEX + 1 :]

#: Output grid (CONVENTIONS.md §2): 60 m x 60 m centred on the ego at t, 240 x 240 cells.
GRID_CELLS = 240
GRID_RESOLUTION_M = 0.25
GRID_LENGTH_M = GRID_CELLS * GRID_RESOLUTION_M

#: Predictor input channels, in this order (CONVENTIONS.md §3: the paper's R, G, B first).
INPUT_CHANNELS: tuple[str, ...] = (
    "unknown",
    "dynamic",
    "static",
    "velocity_u",
    "velocity_v",
    "semantics",
)
INPUT_CHANNEL_UNITS: tuple[str, ...] = ("1", "1", "1", "m/s", "m/s", "1")
#: The probability channels of the inputs (each in [0, 1]).
INPUT_PROBABILITY_CHANNELS: tuple[str, ...] = ("unknown", "dynamic", "static", "semantics")
#: The DOGM state channels of the scene arrays, in this order; they sum to 1.
STATE_CHANNELS: tuple[str, ...] = ("free", "static", "dynamic", "unknown")
POSE_FIELDS: tuple[str, ...] = ("x_m", "y_m", "yaw_rad")
COVARIANCE_FIELDS: tuple[str, ...] = ("var_u", "var_v", "cov_uv")
#: Vector fields on a grid: channel 0 along columns (image right), 1 along rows (image down).
VECTOR_AXES: tuple[str, ...] = ("col", "row")

#: Instance slots per window: ids 1..K-1 name the window's vehicle instances, 0 = none.
MAX_INSTANCES = 256

#: An instance is dynamic when its mean GT speed over t..t+4 is at least this (CONVENTIONS.md §6).
DYNAMIC_SPEED_MPS = 0.5
#: A cell is a vehicle positive from this box coverage on (CONVENTIONS.md §4).
POSITIVE_COVERAGE = 0.5


def window_count(num_keyframes: int) -> int:
    """Windows of a scene: one per run of WINDOW_FRAMES consecutive keyframes (40 -> 34)."""
    return max(0, num_keyframes - WINDOW_FRAMES + 1)


def window_keyframes(window_in_scene: int) -> range:
    """Keyframe indices t-2..t+4 of the scene's window number ``window_in_scene``."""
    return range(window_in_scene, window_in_scene + WINDOW_FRAMES)


def present_keyframe(window_in_scene: int) -> int:
    """Index in its scene of the present keyframe t of window number ``window_in_scene``."""
    return window_in_scene + PRESENT_INDEX
