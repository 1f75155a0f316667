"""The tiny model overfits a handful of synthetic windows on CPU (issue 5, done-when)."""

from __future__ import annotations

import numpy as np
import torch

from predictor.checkpoint import load_run
from predictor.config import preset
from predictor.metrics import iou
from predictor.synthetic import SyntheticWindowConfig, SyntheticWindows, collate_windows
from predictor.train import TrainConfig, train

torch.set_num_threads(1)


def test_tiny_overfits_a_handful_of_windows(tmp_path):
    data = SyntheticWindows(
        4,
        seed=1,
        config=SyntheticWindowConfig(
            grid_cells=32, vehicle_length_cells=(5, 8), vehicle_width_cells=(3, 4)
        ),
    )
    run = preset("tiny")  # lr 2e-3, batch 4: one step sees every window
    result = train(data, run, tmp_path / "run", TrainConfig(steps=500, seed=0, tensorboard=False))
    first, last = np.mean(result.losses[:5]), np.mean(result.losses[-5:])
    assert last < 0.2 * first, (first, last)

    _, model, _ = load_run(tmp_path / "run")
    batch = collate_windows([data[i] for i in range(len(data))])
    with torch.no_grad():
        pred = model(batch.inputs).prediction()  # deterministic: mean of the present Gaussian
    target = batch.vehicle.numpy()
    assert iou(pred.present[:, 0].numpy(), target[:, 0]) > 0.8
    assert iou(pred.semantic[:, :, 0].numpy(), target[:, 1:]) > 0.8
    assert iou(pred.warped[:, :, 0].numpy(), target[:, 1:]) > 0.8
