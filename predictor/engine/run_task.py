"""What a stage's :class:`~predictor.engine.loop.TrainTask` takes from its run config: the
batch size, the gradient clip, the config a checkpoint records, and the check that a resume
continues the same run. The predictor and the camera stage derive these the same way."""

from __future__ import annotations

import json
from typing import Any, Protocol


class OptimSettings(Protocol):
    """The optimiser section of a run config, as far as the loop needs it."""

    @property
    def batch_size(self) -> int: ...

    @property
    def grad_clip_norm(self) -> float | None: ...


class RunSettings(Protocol):
    """A stage's frozen run config: its preset, its optimiser section and its JSON form."""

    @property
    def preset(self) -> str: ...

    @property
    def optim(self) -> OptimSettings: ...

    def to_json(self) -> str: ...

    @staticmethod
    def from_json(text: str) -> RunSettings: ...


class RunConfigTask:
    """Mixin of a task dataclass whose ``run`` field is its run config (see
    :class:`RunSettings`); it supplies the loop's ``batch_size``, ``grad_clip_norm``,
    ``config_json`` and ``resume_mismatch``."""

    run: RunSettings

    @property
    def batch_size(self) -> int:
        return self.run.optim.batch_size

    @property
    def grad_clip_norm(self) -> float | None:
        return self.run.optim.grad_clip_norm

    def config_json(self) -> str:
        return self.run.to_json()

    def resume_mismatch(self, saved_config_json: str) -> str | None:
        """None when the checkpoint's run config equals this run's, else which fields differ."""
        saved = type(self.run).from_json(saved_config_json)
        if saved == self.run:
            return None
        before, now = _flat(json.loads(saved.to_json())), _flat(json.loads(self.run.to_json()))
        fields = [k for k in sorted(set(before) | set(now)) if before.get(k) != now.get(k)]
        named = "; ".join(
            f"{k} {before.get(k)!r} in the checkpoint, {now.get(k)!r} now" for k in fields[:3]
        )
        more = f" and {len(fields) - 3} more" if len(fields) > 3 else ""
        return (
            f"{named or 'the run config differs'}{more}; resume with the options the run was "
            "started with (the same preset and batch size), or train into a new --out"
        )


def _flat(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested JSON object as {"optim.batch_size": 4, ...}."""
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out
