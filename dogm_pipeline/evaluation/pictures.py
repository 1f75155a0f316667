"""Pictures of the worst keyframes of an evaluation (``dogm eval-filter --pictures``).

A keyframe is as bad as its false-dynamic static cells plus ``MISSED_WEIGHT`` per missed
moving vehicle; :class:`KeyframePictures` keeps the ``count`` worst (their states as uint8
and the truth boxes) while the frames stream past, and :meth:`KeyframePictures.write` draws
them with matplotlib: the DOGM states (R unknown, G dynamic, B static, as the paper's Fig. 2),
the false-dynamic static cells in magenta, moving vehicles outlined green when detected and
red when missed, parked ones cyan, other objects grey, the ego a white cross.
"""

from __future__ import annotations

import heapq
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from dogm_pipeline.filter.frames import DogmFrame

if TYPE_CHECKING:
    from dogm_pipeline.evaluation.frame import TruthObject

#: a missed moving vehicle weighs as much as this many false-dynamic cells
MISSED_WEIGHT = 500


@dataclass(order=True)
class _Kept:
    score: float
    order: int
    scene: str = field(compare=False)
    timestamp_us: int = field(compare=False)
    length_m: float = field(compare=False)
    #: (H, W, 3) uint8 RGB of the states
    rgb: NDArray[np.uint8] = field(compare=False, repr=False)
    #: (K, 2) int row, col of the false-dynamic static cells
    false_dynamic_rc: NDArray[np.int64] = field(compare=False, repr=False)
    #: (kind, detected, (4, 2) corners in grid (col, row) pixels) per object
    boxes: list[tuple[str, bool, NDArray[np.float64]]] = field(compare=False, repr=False)
    false_dynamic: int = field(compare=False)
    missed: int = field(compare=False)


class KeyframePictures:
    """Keeps the ``count`` worst keyframes offered to it; :meth:`write` draws them."""

    def __init__(self, count: int) -> None:
        if count < 1:
            raise ValueError(f"count must be >= 1, got {count}")
        self.count = count
        self._heap: list[_Kept] = []
        self._offered = 0

    def offer(
        self,
        scene: str,
        frame: DogmFrame,
        objects: Sequence[TruthObject],
        missed: Sequence[TruthObject],
        false_dynamic: NDArray[np.bool_],
    ) -> None:
        """Offer one scored frame: its truth ``objects``, the ``missed`` moving ones and the
        (H, W) bool false-dynamic static cells."""
        self._offered += 1
        n_false = int(false_dynamic.sum())
        score = n_false + MISSED_WEIGHT * len(missed)
        if len(self._heap) >= self.count and score <= self._heap[0].score:
            return
        st = frame.states
        rgb = (np.clip(np.stack([st[3], st[2], st[1]], -1), 0, 1) * 255 + 0.5).astype(np.uint8)
        missed_ids = {id(o) for o in missed}
        boxes = [(o.kind, id(o) not in missed_ids, _corners_px(frame, o.box)) for o in objects]
        kept = _Kept(
            score=float(score),
            order=-self._offered,
            scene=scene,
            timestamp_us=frame.timestamp_us,
            length_m=frame.grid.length_m,
            rgb=rgb,
            false_dynamic_rc=np.argwhere(false_dynamic),
            boxes=boxes,
            false_dynamic=n_false,
            missed=len(missed),
        )
        if len(self._heap) < self.count:
            heapq.heappush(self._heap, kept)
        else:
            heapq.heapreplace(self._heap, kept)

    def write(self, out_dir: Path) -> list[Path]:
        """Draw the kept keyframes, worst first, as ``<rank>_<scene>_<timestamp>.png`` plus
        ``worst_keyframes.json``; returns the PNG paths."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        out_dir.mkdir(parents=True, exist_ok=True)
        paths = []
        summary = []
        # any other kind (the few-point movers: not scored) grey like "other"
        colours = {"moving": "#00ff00", "parked": "#00ffff", "other": "#909090"}
        for rank, k in enumerate(sorted(self._heap, reverse=True)):
            fig, ax = plt.subplots(figsize=(10, 10), dpi=100)
            ax.imshow(k.rgb, interpolation="nearest")
            if len(k.false_dynamic_rc):
                ax.scatter(
                    k.false_dynamic_rc[:, 1], k.false_dynamic_rc[:, 0], s=1, c="#ff00ff",
                    marker="s", linewidths=0, label="false-dynamic static cells",
                )  # fmt: skip
            for kind, detected, corners in k.boxes:
                colour = (
                    "#ff2020"
                    if kind == "moving" and not detected
                    else colours.get(kind, colours["other"])
                )
                loop = np.vstack([corners, corners[:1]])
                ax.plot(loop[:, 0], loop[:, 1], color=colour, lw=1.2 if kind != "other" else 0.6)
            h, w = k.rgb.shape[:2]
            ax.plot([w / 2], [h / 2], marker="+", color="white", ms=12)
            ax.set_xlim(-0.5, w - 0.5)  # boxes beyond the grid do not widen the picture
            ax.set_ylim(h - 0.5, -0.5)
            ax.set_title(
                f"{k.scene} t={k.timestamp_us} us: {k.false_dynamic} false-dynamic static "
                f"cells, {k.missed} missed movers\nR unknown, G dynamic, B static; boxes: green "
                "moving detected, red missed, cyan parked, grey other; magenta false dynamic",
                fontsize=9,
            )
            ax.set_axis_off()
            path = out_dir / f"{rank:02d}_{k.scene}_{k.timestamp_us}.png"
            fig.savefig(path, bbox_inches="tight")
            plt.close(fig)
            paths.append(path)
            summary.append(
                {
                    "png": path.name,
                    "scene": k.scene,
                    "timestamp_us": k.timestamp_us,
                    "false_dynamic_static_cells": k.false_dynamic,
                    "missed_movers": k.missed,
                }
            )
        (out_dir / "worst_keyframes.json").write_text(json.dumps(summary, indent=1))
        return paths


def _corners_px(frame: DogmFrame, box: NDArray[np.float64]) -> NDArray[np.float64]:
    """(4, 2) (col, row) pixel coordinates of a world box (x, y, yaw, length, width)."""
    x, y, yaw, length, width = (float(v) for v in box[:5])
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], np.float64) * [length / 2, width / 2]
    wx = x + c * local[:, 0] - s * local[:, 1] - frame.grid_pose.x_m
    wy = y + s * local[:, 0] + c * local[:, 1] - frame.grid_pose.y_m
    rc = frame.grid.local_to_pixel(np.stack([wx, wy], -1))
    return rc[:, ::-1]
