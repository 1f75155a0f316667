"""Baselines: PredRNN (ST-LSTM) and copy-the-present."""

from __future__ import annotations

import math

import pytest
import torch

from predictor.baselines import CopyPresent, PredRNN, SpatioTemporalLSTMCell
from predictor.config import PredRNNConfig, preset
from predictor.model import build_model

torch.set_num_threads(1)


def test_copy_present_is_the_semantics_channel():
    x = torch.rand(2, 3, 6, 16, 16)
    out = CopyPresent(horizon=4)(x)
    pred = out.prediction()
    assert torch.equal(pred.present[:, 0], x[:, -1, 5])
    for k in range(4):
        assert torch.equal(pred.semantic[:, k, 0], x[:, -1, 5])
    assert pred.warped is None and pred.flow is None
    assert list(CopyPresent().parameters()) == []  # nothing to train
    with pytest.raises(ValueError, match="channels"):
        CopyPresent()(x[:, :, :4])
    with pytest.raises(ValueError, match="semantics"):
        CopyPresent(input_channels=("unknown",))


def test_st_lstm_cell_by_hand():
    cell = SpatioTemporalLSTMCell(2, 3, kernel_size=3, forget_bias=1.0)
    for p in cell.parameters():
        torch.nn.init.zeros_(p)
    x = torch.rand(1, 2, 4, 4)
    h, c, m = (torch.rand(1, 3, 4, 4) for _ in range(3))
    h2, c2, m2 = cell(x, h, c, m)
    s1 = 1.0 / (1.0 + math.exp(-1.0))
    # Zero weights: gates are sigmoid(0) = 1/2 (forget: sigmoid(forget_bias)), g = tanh(0) = 0.
    torch.testing.assert_close(c2, s1 * c)
    torch.testing.assert_close(m2, s1 * m)
    torch.testing.assert_close(h2, torch.zeros_like(h2))


def test_predrnn_shapes_and_present():
    cfg = preset("predrnn-tiny").model
    assert isinstance(cfg, PredRNNConfig)
    model = build_model(cfg)
    assert isinstance(model, PredRNN)
    x = torch.rand(2, 3, 6, 32, 32)
    out = model(x)
    assert out.future_logits.shape == (2, 4, 1, 32, 32)
    assert out.present_logits is None and out.flow is None and out.warped is None
    assert torch.equal(out.present_probs[:, 0], x[:, -1, 5])
    # Four-channel input already selected by a loader gives the same result.
    sel = x[:, :, [0, 1, 2, 5]]
    torch.testing.assert_close(model(sel).future_logits, out.future_logits)
    with pytest.raises(ValueError, match="patch_size"):
        model(x[..., :30, :30])


def test_predrnn_feeds_its_predictions_back():
    torch.manual_seed(0)
    model = build_model(preset("predrnn-tiny").model)
    x = torch.rand(1, 3, 6, 16, 16)
    base = model(x).future_logits
    # Changing the output layer changes t+1 and, through the feedback, the later steps
    # beyond what the output layer alone explains.
    with torch.no_grad():
        model.conv_last.bias += 3.0
    shifted = model(x).future_logits
    delta = shifted - base
    torch.testing.assert_close(delta[:, 0], torch.full_like(delta[:, 0], 3.0))
    assert not torch.allclose(delta[:, 1], torch.full_like(delta[:, 1], 3.0))


def test_predrnn_paper_sizes_and_validation():
    cfg = preset("predrnn").model
    assert isinstance(cfg, PredRNNConfig)
    assert (cfg.num_layers, cfg.num_hidden, cfg.patch_size) == (4, 128, 4)
    assert cfg.input_channels == ("unknown", "dynamic", "static", "semantics")
    with pytest.raises(ValueError, match="end with 'semantics'"):
        PredRNNConfig(input_channels=("semantics", "unknown"))
    with pytest.raises(ValueError, match="num_layers"):
        PredRNNConfig(num_layers=0)
