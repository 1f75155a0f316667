"""Overlap of moving rectangles, used to keep the agents of a scene from colliding."""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from numpy.typing import NDArray


class _Moving(Protocol):
    @property
    def size_wlh_m(self) -> tuple[float, float, float]: ...

    def state(self, time_s: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray, NDArray]: ...


class CollisionChecker:
    """Oriented-rectangle overlap of agents every 0.1 s (with a 0.8 m safety margin)."""

    def __init__(self, duration_s: float) -> None:
        self.t = np.arange(0.0, duration_s + 1e-9, 0.1)
        self.tracks: list[tuple[NDArray[np.float64], NDArray[np.bool_], float, float]] = []

    def _track(self, agent: _Moving):
        pose, _, _, present = agent.state(self.t)
        return pose, present, agent.size_wlh_m[1] + 0.8, agent.size_wlh_m[0] + 0.8

    def add(self, agent: _Moving) -> None:
        self.tracks.append(self._track(agent))

    def collides(self, agent: _Moving) -> bool:
        pose, present, length, width = self._track(agent)
        for other, other_present, ol, ow in self.tracks:
            both = present & other_present
            if not np.any(both):
                continue
            if np.any(_rects_overlap(pose[both], length, width, other[both], ol, ow)):
                return True
        return False


def _rects_overlap(a, al: float, aw: float, b, bl: float, bw: float) -> NDArray[np.bool_]:
    """Separating-axis overlap test of oriented rectangles, vectorised over (N, 3) poses."""
    d = b[:, :2] - a[:, :2]
    sep = np.zeros(len(a), dtype=bool)
    for yaw in (a[:, 2], a[:, 2] + math.pi / 2, b[:, 2], b[:, 2] + math.pi / 2):
        ax = np.stack([np.cos(yaw), np.sin(yaw)], axis=-1)
        ra = _half_extent(a[:, 2], al, aw, ax)
        rb = _half_extent(b[:, 2], bl, bw, ax)
        sep |= np.abs(np.sum(d * ax, axis=-1)) > ra + rb
    return ~sep


def _half_extent(yaw, length: float, width: float, axis) -> NDArray[np.float64]:
    u = np.stack([np.cos(yaw), np.sin(yaw)], axis=-1)
    w = np.stack([-np.sin(yaw), np.cos(yaw)], axis=-1)
    return 0.5 * length * np.abs(np.sum(u * axis, axis=-1)) + 0.5 * width * np.abs(
        np.sum(w * axis, axis=-1)
    )
