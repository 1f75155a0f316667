"""A model's prediction of one window as numpy arrays, and the window as the model saw it.

The window is read through the predictor's own loader (:class:`WindowDataset`, i.e. through
``data_schemas``), so a figure shows exactly the tensors the model was given; the drawing
is :mod:`dogm_pipeline.render`'s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from data_schemas import v1
from dogm_pipeline.render.window_view import WindowView, ego_box_of_store, scene_of_window
from predictor.data.batch import WindowBatch
from predictor.data.chunks import WindowChunkReader
from predictor.data.dataset import WindowDataset
from predictor.errors import ConfigError
from predictor.model.network import FlowGuidedPredictor
from predictor.model.outputs import ModelOutput
from predictor.warp import flow_normalised_to_cells


@dataclass(frozen=True, kw_only=True)
class PredictionView:
    """One window's prediction on the output grid.

    Attributes:
        label: what predicted it (the run, its step).
        present: (H, W) float32 Y_hat_t in [0, 1].
        semantic: (P, H, W) float32 Y_hat_{t+1..t+P}, or None (flow-only runs).
        warped: (P, H, W) float32 W_{t+1..t+P}, or None (no flow head).
        flow_cells: (P, 2, H, W) float32 predicted backward flow, cells, (col, row), or None.
        samples: further predictions drawn from the present distribution (CVAE samples).
    """

    label: str
    present: NDArray[np.float32] = field(repr=False)
    semantic: NDArray[np.float32] | None = field(repr=False)
    warped: NDArray[np.float32] | None = field(repr=False)
    flow_cells: NDArray[np.float32] | None = field(repr=False)
    samples: tuple[PredictionView, ...] = ()

    def sequence(self, kind: str) -> NDArray[np.float32] | None:
        """(1 + P, H, W) grids t..t+P of ``semantic`` or ``warped`` (W_t = Y_hat_t), or None."""
        future = getattr(self, kind)
        if future is None:
            return None
        return np.concatenate([self.present[None], future], axis=0)


def prediction_view_of(label: str, output: ModelOutput, j: int = 0) -> PredictionView:
    """The prediction of window ``j`` of a batch's model output, as numpy arrays."""
    pred = output.prediction()

    def grid(t: torch.Tensor | None) -> NDArray[np.float32] | None:
        return None if t is None else t[j, :, 0].cpu().numpy().astype(np.float32)

    flow = None if pred.flow is None else flow_normalised_to_cells(pred.flow[j]).cpu().numpy()
    return PredictionView(
        label=label,
        present=pred.present[j, 0].cpu().numpy().astype(np.float32),
        semantic=grid(pred.semantic),
        warped=grid(pred.warped),
        flow_cells=None if flow is None else flow.astype(np.float32),
    )


@torch.no_grad()
def predict(
    model: nn.Module, batch: WindowBatch, label: str, *, samples: int = 0, seed: int = 0
) -> PredictionView:
    """The deterministic prediction (latent at the present mean) of the batch's first
    window and, with ``samples`` >= 1, that many CVAE samples of it.

    Raises:
        ConfigError: samples asked of a model without a latent distribution.
    """
    if samples and not isinstance(model, FlowGuidedPredictor):
        raise ConfigError(
            f"--samples {samples} needs a flow-guided run with a latent distribution; "
            f"{type(model).__name__} is deterministic (leave --samples out)"
        )
    model = model.eval()
    device = next(iter(model.parameters()), torch.empty(0)).device
    inputs = batch.inputs[:1].to(device)
    view = prediction_view_of(label, model(inputs, None, "present_mean"))
    if not samples:
        return view
    assert isinstance(model, FlowGuidedPredictor)
    torch.manual_seed(seed)
    drawn = tuple(
        prediction_view_of(f"sample {i + 1}", out)
        for i, out in enumerate(model.sample(inputs, samples))
    )
    return PredictionView(
        label=view.label,
        present=view.present,
        semantic=view.semantic,
        warped=view.warped,
        flow_cells=view.flow_cells,
        samples=drawn,
    )


def window_from_loader(
    dataset: WindowDataset, store: v1.Store, index: int
) -> tuple[WindowView, WindowBatch]:
    """Store window ``index`` as the loader serves it (a batch of one) and as a view.

    Raises:
        ConfigError: the window is not complete (the loader serves complete windows only).
    """
    item = int(np.searchsorted(dataset.indices, index))
    if item >= len(dataset.indices) or int(dataset.indices[item]) != index:
        raise ConfigError(
            f"window {index} of store {store.path} is not complete; finish it with dogm preprocess"
        )
    batch = dataset.__getitems__([item])
    pose_dir = Path(dataset.store) / v1.WINDOWS_GROUP / "frame_pose"
    frame_pose = WindowChunkReader(pose_dir).read(index).astype(np.float64)
    scene = scene_of_window(store, index)
    view = WindowView(
        inputs=batch.inputs[0].numpy(),
        vehicle=batch.vehicle[0].numpy(),
        flow=batch.flow[0].numpy(),
        flow_valid=batch.flow_valid[0].numpy(),
        instance=batch.instance[0].numpy(),
        instance_dynamic=batch.instance_dynamic[0].numpy(),
        frame_pose=frame_pose,
        index=index,
        scene=scene.name,
        window_in_scene=index - scene.window_start,
        split=scene.split,
        ego=ego_box_of_store(store),
    )
    return view, batch


def preview_window(
    store_path: Path | str, splits: Sequence[str | None]
) -> tuple[WindowView, WindowBatch] | None:
    """The first complete window of the first of ``splits`` the store has (None: any split),
    as a view and a batch of one; None when the store has no complete window at all."""
    store = v1.open_store(store_path)
    known = store.attributes.counts.windows_per_split
    for split in splits:
        if split is not None and not known.get(split):
            continue
        dataset = WindowDataset(store_path, splits=None if split is None else [split])
        if len(dataset):
            return window_from_loader(dataset, store, int(dataset.indices[0]))
    return None
