"""The flow-guided network: shapes per output mode, channel selection, latent modes."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from predictor.config import PRESETS, FlowGuidedConfig, preset
from predictor.data.batch import INPUT_CHANNELS
from predictor.model import build_model, future_gt_tensor, select_channels
from predictor.model.layers import ConvGRUCell, ConvLSTM
from predictor.model.outputs import ChannelSelectionError
from predictor.synthetic import SyntheticWindowConfig, SyntheticWindows, collate_windows
from predictor.warp import recursive_warp

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def batch():
    ds = SyntheticWindows(2, seed=3, config=SyntheticWindowConfig(grid_cells=32))
    return collate_windows([ds[0], ds[1]])


@pytest.mark.parametrize(
    ("mode", "has_sem", "has_flow"),
    [("both", True, True), ("semantics", True, False), ("flow", False, True)],
)
def test_output_shapes_per_mode(batch, mode, has_sem, has_flow):
    cfg = dataclasses.replace(preset("tiny").model, output_mode=mode)
    torch.manual_seed(0)
    model = build_model(cfg)
    gt = future_gt_tensor(batch.vehicle, batch.flow, batch.flow_valid)
    out = model(batch.inputs, gt, "future")
    b, h, w = 2, 32, 32
    assert out.present_logits.shape == (b, 1, h, w)
    assert (out.future_logits is not None) == has_sem
    assert (out.flow is not None) == has_flow
    assert (out.warped is not None) == has_flow
    if has_sem:
        assert out.future_logits.shape == (b, 4, 1, h, w)
    if has_flow:
        assert out.flow.shape == (b, 4, 2, h, w)
        # W is the recursive backward warp of sigmoid(Y_t) by the predicted flow.
        torch.testing.assert_close(out.warped, recursive_warp(out.present_probs, out.flow))
    assert out.present_mu.shape == out.future_mu.shape == (b, cfg.latent_dim)
    pred = out.prediction()
    assert pred.present.min() >= 0 and pred.present.max() <= 1


def test_log_sigma_is_clamped(batch):
    torch.manual_seed(0)
    model = build_model(preset("tiny").model)
    # Push the present distribution's pooled output far out.
    with torch.no_grad():
        model.present_distribution.head[1].bias[8:] = 100.0
    out = model(batch.inputs)
    assert out.present_log_sigma.max().item() == 5.0


def test_latent_modes(batch):
    torch.manual_seed(0)
    model = build_model(preset("tiny").model).eval()
    with torch.no_grad():
        a = model(batch.inputs, latent="present_mean").prediction().semantic
        b = model(batch.inputs, latent="present_mean").prediction().semantic
        torch.manual_seed(1)
        s1 = model(batch.inputs, latent="present_sample").prediction().semantic
        s2 = model(batch.inputs, latent="present_sample").prediction().semantic
    assert torch.equal(a, b)  # the mean is deterministic
    assert not torch.equal(s1, s2)  # samples differ
    with pytest.raises(ValueError, match="needs future_gt"):
        model(batch.inputs, latent="future")
    with pytest.raises(ValueError, match="latent must be one of"):
        model(batch.inputs, latent="posterior")  # type: ignore[arg-type]


def test_channel_selection(batch):
    names = ("unknown", "dynamic", "static", "semantics")
    selected = select_channels(batch.inputs, names)
    assert selected.shape[2] == 4
    torch.testing.assert_close(selected[:, :, 3], batch.inputs[:, :, 5])
    # Already-selected inputs pass through.
    assert select_channels(selected, names) is selected
    with pytest.raises(ChannelSelectionError, match="channels"):
        select_channels(batch.inputs[:, :, :5], names)
    # A no-velocity model runs on the full 6-channel batch.
    cfg = dataclasses.replace(preset("tiny").model, input_channels=names)
    out = build_model(cfg)(batch.inputs)
    assert out.present_logits.shape == (2, 1, 32, 32)


def test_grid_must_divide_the_encoder_stride(batch):
    model = build_model(preset("tiny").model)
    with pytest.raises(ValueError, match="divisible"):
        model(batch.inputs[..., :30, :30])


def test_paper_sizes():
    cfg = preset("paper").model
    assert isinstance(cfg, FlowGuidedConfig)
    assert (cfg.convlstm_layers, cfg.convlstm_hidden, cfg.latent_dim) == (4, 128, 32)
    assert cfg.gru_units_per_step == 3 and cfg.horizon == 4 and cfg.num_past == 3
    assert (cfg.min_log_sigma, cfg.max_log_sigma) == (-5.0, 5.0)
    assert cfg.input_channels == INPUT_CHANNELS and cfg.output_mode == "both"
    assert 240 % cfg.downsample == 0
    run = preset("paper")
    assert (run.optim.learning_rate, run.optim.weight_decay, run.optim.batch_size) == (
        3e-4,
        1e-7,
        18,
    )
    model = build_model(cfg)
    assert len(model.temporal.cells) == 4 and len(model.decoder) == 3


def test_table_one_presets():
    for size in ("", "tiny-"):
        for out, mode in (("sem", "semantics"), ("flow", "flow"), ("both", "both")):
            for vel, has_vel in (("vel", True), ("novel", False)):
                cfg = PRESETS[f"{size}{out}-{vel}"].model
                assert isinstance(cfg, FlowGuidedConfig)
                assert cfg.output_mode == mode
                assert ("velocity_u" in cfg.input_channels) == has_vel
    assert preset("tiny_flow_novel") == PRESETS["tiny-flow-novel"]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"input_channels": ("speed",)}, "unknown channels"),
        ({"convlstm_layers": 0}, "convlstm_layers"),
        ({"output_mode": "all"}, "output_mode"),
        ({"kernel_size": 4}, "kernel_size"),
        ({"min_log_sigma": 5.0, "max_log_sigma": -5.0}, "min_log_sigma"),
        ({"encoder_channels": ()}, "encoder_channels"),
    ],
)
def test_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FlowGuidedConfig(**kwargs)


def test_recurrent_cells_shapes():
    lstm = ConvLSTM(3, 8, num_layers=2)
    assert lstm(torch.rand(2, 3, 3, 8, 8)).shape == (2, 8, 8, 8)
    gru = ConvGRUCell(4, 8)
    h = torch.rand(2, 8, 8, 8)
    out = gru(torch.rand(2, 4, 8, 8), h)
    assert out.shape == h.shape and out.abs().max() <= 1.0 + h.abs().max()
