"""Frozen configurations of the predictor: model, losses, optimiser, and the named presets.

A run is described by one :class:`RunConfig` (model + loss + optimiser); it is written into
every checkpoint as JSON so that a run directory is self-describing. Presets:

- ``paper``: the network of Asghar et al. at 240 x 240 (velocity in, semantics + flow out).
- ``tiny``: the same architecture, ~0.3 M parameters, run on the grid area-averaged by 2
  (outputs upsampled back, warp on the full grid), Adam 2e-3: for CPU tests and demos.
- the six rows of the paper's Table I, velocity in/out x semantics only / flow only / both:
  ``sem-vel``, ``sem-novel``, ``flow-vel``, ``flow-novel``, ``both-vel`` (= ``paper``),
  ``both-novel``, and the same six prefixed with ``tiny-``.
- the PredRNN baseline: ``predrnn`` (ST-LSTM 4 x 128, patch 4) and ``predrnn-tiny``.

Preset names accept ``_`` for ``-``.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any, Literal

from data_schemas import v1
from predictor.data.batch import INPUT_CHANNELS
from predictor.errors import ConfigError, PredictorError

OutputMode = Literal["semantics", "flow", "both"]
OUTPUT_MODES: tuple[str, ...] = ("semantics", "flow", "both")

#: Input channels without the DOGM velocity (the "velocity out" rows of Table I).
CHANNELS_NO_VELOCITY: tuple[str, ...] = ("unknown", "dynamic", "static", "semantics")
#: The paper's 4-channel semantic-OGM input of the PredRNN baseline.
SEMANTIC_OGM_CHANNELS: tuple[str, ...] = ("unknown", "dynamic", "static", "semantics")


class UnknownPresetError(PredictorError):
    """A preset name that is not defined."""


def _check_channels(name: str, channels: tuple[str, ...]) -> None:
    if not channels:
        raise ConfigError(f"{name} is empty; name at least one of {INPUT_CHANNELS}")
    bad = [c for c in channels if c not in INPUT_CHANNELS]
    if bad:
        raise ConfigError(f"{name} has unknown channels {bad}; choose from {INPUT_CHANNELS}")
    if len(set(channels)) != len(channels):
        raise ConfigError(f"{name} repeats a channel: {channels}")


@dataclass(frozen=True, kw_only=True)
class FlowGuidedConfig:
    """The flow-guided predictor (paper §III-D).

    Attributes:
        input_channels: names from ``INPUT_CHANNELS``, in the order fed to the network.
        num_past: input keyframes t-2..t.
        horizon: future steps P (t+1..t+P).
        encoder_channels: channels of each stride-2 stage of the per-frame encoder; the
            feature grid is the input grid divided by ``2 ** len(encoder_channels)``.
        convlstm_layers, convlstm_hidden: the temporal block (paper: 4 x 128).
        latent_dim: dimensions of the present and future diagonal Gaussians (paper: 32).
        distribution_channels: channels of the convolutions before spatial pooling.
        gru_units_per_step: ConvGRU units of the decoder (paper: 3).
        output_mode: ``both`` (Y and F, hence W), ``semantics`` (Y only), ``flow`` (F only,
            the future grids are the warped W).
        kernel_size: of every recurrent convolution.
        min_log_sigma, max_log_sigma: clamp of the Gaussians' log sigma (FIERY: -5, 5).
        groupnorm_groups: groups of the GroupNorm after each convolution (capped by width).
        input_downsample: the network runs on the input grid area-averaged by this factor
            and its outputs (logits, flows) are bilinearly upsampled back; the warp runs on
            the full grid. 1 for the paper; > 1 makes the tiny presets cheap on a CPU.
    """

    input_channels: tuple[str, ...] = INPUT_CHANNELS
    num_past: int = v1.INPUT_FRAMES
    horizon: int = v1.FUTURE_FRAMES
    encoder_channels: tuple[int, ...] = (64, 128)
    convlstm_layers: int = 4
    convlstm_hidden: int = 128
    latent_dim: int = 32
    distribution_channels: int = 64
    gru_units_per_step: int = 3
    output_mode: OutputMode = "both"
    kernel_size: int = 3
    min_log_sigma: float = -5.0
    max_log_sigma: float = 5.0
    groupnorm_groups: int = 8
    input_downsample: int = 1

    kind: Literal["flow_guided"] = "flow_guided"

    def __post_init__(self) -> None:
        _check_channels("input_channels", self.input_channels)
        for name in ("num_past", "horizon", "convlstm_layers", "convlstm_hidden"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("latent_dim", "distribution_channels", "gru_units_per_step"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.encoder_channels or min(self.encoder_channels) < 1:
            raise ConfigError(
                f"encoder_channels must name >= 1 positive widths, got {self.encoder_channels}"
            )
        if self.output_mode not in OUTPUT_MODES:
            raise ConfigError(
                f"output_mode must be one of {OUTPUT_MODES}, got {self.output_mode!r}"
            )
        if self.kernel_size < 1 or self.kernel_size % 2 == 0:
            raise ConfigError(f"kernel_size must be odd and >= 1, got {self.kernel_size}")
        if not self.min_log_sigma < self.max_log_sigma:
            raise ConfigError(
                f"min_log_sigma ({self.min_log_sigma}) must be < max_log_sigma "
                f"({self.max_log_sigma})"
            )
        if self.groupnorm_groups < 1:
            raise ConfigError(f"groupnorm_groups must be >= 1, got {self.groupnorm_groups}")
        if self.input_downsample < 1:
            raise ConfigError(f"input_downsample must be >= 1, got {self.input_downsample}")

    @property
    def downsample(self) -> int:
        """Input cells per feature cell along each axis."""
        return self.input_downsample * 2 ** len(self.encoder_channels)

    @property
    def predicts_semantics(self) -> bool:
        """Whether the future head outputs the semantic grids Y_{t+1..t+P}."""
        return self.output_mode in ("semantics", "both")

    @property
    def predicts_flow(self) -> bool:
        """Whether the future head outputs flows F_{t+1..t+P} (and hence warped grids W)."""
        return self.output_mode in ("flow", "both")


@dataclass(frozen=True, kw_only=True)
class PredRNNConfig:
    """PredRNN (Wang et al., ST-LSTM) on the 4-channel semantic-OGM input, BCE loss.

    The network reads the input frames patch-wise (space-to-depth by ``patch_size``) and
    predicts the vehicle grid of each future step; each prediction is fed back as the next
    input frame's semantics channel while the occupancy-state channels stay those of t.

    Attributes:
        input_channels: names from ``INPUT_CHANNELS``; the last must be ``semantics``.
        num_past, horizon: as for the flow-guided model.
        num_layers, num_hidden: ST-LSTM stack (thuml: 4 x 128).
        patch_size: space-to-depth factor (thuml: 4).
        kernel_size: of the ST-LSTM convolutions (thuml: 5).
        forget_bias: added to the forget gates (thuml: 1.0).
    """

    input_channels: tuple[str, ...] = SEMANTIC_OGM_CHANNELS
    num_past: int = v1.INPUT_FRAMES
    horizon: int = v1.FUTURE_FRAMES
    num_layers: int = 4
    num_hidden: int = 128
    patch_size: int = 4
    kernel_size: int = 5
    forget_bias: float = 1.0

    kind: Literal["predrnn"] = "predrnn"

    def __post_init__(self) -> None:
        _check_channels("input_channels", self.input_channels)
        if self.input_channels[-1] != "semantics":
            raise ConfigError(
                f"input_channels must end with 'semantics' (fed back), got {self.input_channels}"
            )
        for name in ("num_past", "horizon", "num_layers", "num_hidden", "patch_size"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.kernel_size < 1 or self.kernel_size % 2 == 0:
            raise ConfigError(f"kernel_size must be odd and >= 1, got {self.kernel_size}")


ModelConfig = FlowGuidedConfig | PredRNNConfig


@dataclass(frozen=True, kw_only=True)
class LossConfig:
    """Loss weights of the paper (§III-E, §IV-B).

    Attributes:
        pos_weight: BCE weight of positive cells (paper: 5).
        present_weight, future_weight, warped_weight: lambda_d, lambda_b, lambda_w.
        flow_weight: lambda_f of the L1 on normalised flow over GT vehicle cells.
        kl_weight: lambda_k of KL(future || present).
        target_threshold: GT coverage >= this is a positive target (CONVENTIONS §4).
        warped_eps: clamp of the warped probabilities before the log.
    """

    pos_weight: float = 5.0
    present_weight: float = 1.0
    future_weight: float = 1.0
    warped_weight: float = 1.0
    flow_weight: float = 0.05
    kl_weight: float = 0.005
    target_threshold: float = 0.5
    warped_eps: float = 1e-6

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value < 0:
                raise ConfigError(f"{f.name} must be >= 0, got {value}")
        if self.pos_weight <= 0:
            raise ConfigError(f"pos_weight must be > 0, got {self.pos_weight}")
        if not 0.0 < self.target_threshold <= 1.0:
            raise ConfigError(f"target_threshold must be in (0, 1], got {self.target_threshold}")
        if not 0.0 < self.warped_eps < 0.5:
            raise ConfigError(f"warped_eps must be in (0, 0.5), got {self.warped_eps}")


@dataclass(frozen=True, kw_only=True)
class OptimConfig:
    """Adam as in the paper: lr 3e-4, weight decay 1e-7, batch 18 (per process)."""

    learning_rate: float = 3e-4
    weight_decay: float = 1e-7
    batch_size: int = 18
    grad_clip_norm: float | None = None

    def __post_init__(self) -> None:
        if self.learning_rate <= 0:
            raise ConfigError(f"learning_rate must be > 0, got {self.learning_rate}")
        if self.weight_decay < 0:
            raise ConfigError(f"weight_decay must be >= 0, got {self.weight_decay}")
        if self.batch_size < 1:
            raise ConfigError(f"batch_size must be >= 1, got {self.batch_size}")
        if self.grad_clip_norm is not None and self.grad_clip_norm <= 0:
            raise ConfigError(f"grad_clip_norm must be > 0 or None, got {self.grad_clip_norm}")


@dataclass(frozen=True, kw_only=True)
class RunConfig:
    """Everything that defines a trained model: preset name, model, loss and optimiser."""

    preset: str
    model: ModelConfig
    loss: LossConfig = field(default_factory=LossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)

    def __post_init__(self) -> None:
        if not self.preset:
            raise ConfigError("preset must be a non-empty name")

    def with_batch_size(self, batch_size: int) -> RunConfig:
        """The same run with another batch size."""
        return dataclasses.replace(
            self, optim=dataclasses.replace(self.optim, batch_size=batch_size)
        )

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict (tuples become lists)."""
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        """Canonical JSON (sorted keys), stored in checkpoints."""
        return json.dumps(self.to_dict(), sort_keys=True)

    @staticmethod
    def from_dict(data: dict[str, Any]) -> RunConfig:
        """Inverse of :meth:`to_dict`; raises ``ValueError`` naming a bad field."""
        model_data = dict(data["model"])
        kind = model_data.get("kind")
        model_cls: type[FlowGuidedConfig] | type[PredRNNConfig]
        if kind == "flow_guided":
            model_cls = FlowGuidedConfig
        elif kind == "predrnn":
            model_cls = PredRNNConfig
        else:
            raise ConfigError(f"model.kind must be 'flow_guided' or 'predrnn', got {kind!r}")
        model = model_cls(**_tuplify(model_data))
        return RunConfig(
            preset=str(data["preset"]),
            model=model,
            loss=LossConfig(**data.get("loss", {})),
            optim=OptimConfig(**data.get("optim", {})),
        )

    @staticmethod
    def from_json(text: str) -> RunConfig:
        """Inverse of :meth:`to_json`."""
        return RunConfig.from_dict(json.loads(text))


def _tuplify(data: dict[str, Any]) -> dict[str, Any]:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}


# --------------------------------------------------------------------------- presets

_PAPER_MODEL = FlowGuidedConfig()
_TINY_MODEL = FlowGuidedConfig(
    encoder_channels=(8, 16, 16),
    convlstm_layers=2,
    convlstm_hidden=32,
    latent_dim=8,
    distribution_channels=16,
    gru_units_per_step=2,
    groupnorm_groups=4,
    input_downsample=2,
)
#: The tiny presets train with a larger step so that a few hundred CPU steps mean something.
_TINY_OPTIM = OptimConfig(learning_rate=2e-3, batch_size=4)
_ABLATION_OUTPUTS: dict[str, OutputMode] = {"sem": "semantics", "flow": "flow", "both": "both"}
_ABLATION_INPUTS: dict[str, tuple[str, ...]] = {
    "vel": INPUT_CHANNELS,
    "novel": CHANNELS_NO_VELOCITY,
}


def _build_presets() -> dict[str, RunConfig]:
    presets: dict[str, RunConfig] = {
        "paper": RunConfig(preset="paper", model=_PAPER_MODEL),
        "tiny": RunConfig(preset="tiny", model=_TINY_MODEL, optim=_TINY_OPTIM),
        "predrnn": RunConfig(preset="predrnn", model=PredRNNConfig()),
        "predrnn-tiny": RunConfig(
            preset="predrnn-tiny",
            model=PredRNNConfig(num_layers=2, num_hidden=32, kernel_size=3, patch_size=4),
            optim=_TINY_OPTIM,
        ),
    }
    for out_name, mode in _ABLATION_OUTPUTS.items():
        for in_name, channels in _ABLATION_INPUTS.items():
            name = f"{out_name}-{in_name}"
            presets[name] = RunConfig(
                preset=name,
                model=dataclasses.replace(_PAPER_MODEL, output_mode=mode, input_channels=channels),
            )
            presets[f"tiny-{name}"] = RunConfig(
                preset=f"tiny-{name}",
                model=dataclasses.replace(_TINY_MODEL, output_mode=mode, input_channels=channels),
                optim=_TINY_OPTIM,
            )
    return presets


PRESETS: dict[str, RunConfig] = _build_presets()

#: The six rows of Table I in the paper's order, as (velocity in, output mode, suffix).
TABLE_I_ROWS: tuple[tuple[bool, OutputMode, str], ...] = (
    (False, "semantics", "sem-novel"),
    (True, "semantics", "sem-vel"),
    (False, "flow", "flow-novel"),
    (True, "flow", "flow-vel"),
    (False, "both", "both-novel"),
    (True, "both", "both-vel"),
)


def preset(name: str) -> RunConfig:
    """The named preset; raises :class:`UnknownPresetError` listing the known names."""
    key = name.strip().lower().replace("_", "-")
    if key not in PRESETS:
        raise UnknownPresetError(
            f"unknown preset {name!r}; choose one of {', '.join(sorted(PRESETS))}"
        )
    return PRESETS[key]
