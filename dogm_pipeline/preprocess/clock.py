"""Where preprocessing spends its time: named stages timed where they run.

The code of a scene marks its stages with ``with stage("ground_truth"): ...``. Without an
active :class:`StageClock` (every normal run) that is a no-op; inside ``with measuring(clock)``
(``dogm bench preprocess``) each stage adds its wall and CPU seconds to the clock. Stages nest:
a stage is charged its own time only, the time of the stages inside it goes to those, so
the stages of a run add up to its total.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from contextvars import ContextVar
from typing import Any, TypeVar

#: The stages of a scene, in pipeline order. ``other`` is the scene task's own time outside
#: every named stage (store bookkeeping, window packaging).
STAGES: tuple[str, ...] = (
    "read",
    "sensor_model",
    "filter_cycle",
    "keyframe_output",
    "ground_truth",
    "allocentric",
    "semantics",
    "write",
    "other",
)

_F = TypeVar("_F", bound=Callable[..., Any])


class StageClock:
    """Wall and CPU seconds (``time.process_time``: every thread of the process) per stage."""

    def __init__(self) -> None:
        self.wall_s: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        self.cpu_s: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        self.calls: dict[str, int] = dict.fromkeys(STAGES, 0)
        self._stack: list[str] = []
        self._since = (0.0, 0.0)

    def _charge(self) -> None:
        """Charge the time since the last event to the innermost open stage."""
        now = (time.perf_counter(), time.process_time())
        if self._stack:
            name = self._stack[-1]
            self.wall_s[name] += now[0] - self._since[0]
            self.cpu_s[name] += now[1] - self._since[1]
        self._since = now

    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the block as stage ``name`` (one of :data:`STAGES`)."""
        if name not in self.wall_s:
            raise ValueError(f"unknown stage {name!r}; the stages are {list(STAGES)}")
        self._charge()
        self._stack.append(name)
        self.calls[name] += 1
        try:
            yield
        finally:
            self._charge()
            self._stack.pop()


_ACTIVE: ContextVar[StageClock | None] = ContextVar("dogm_stage_clock", default=None)
_NO_CLOCK = contextlib.nullcontext()


def stage(name: str) -> contextlib.AbstractContextManager[Any]:
    """The block as stage ``name`` of the active clock; a no-op when none is active."""
    clock = _ACTIVE.get()
    return _NO_CLOCK if clock is None else clock.stage(name)


def timed(name: str, fn: _F) -> _F:
    """``fn`` with every call timed as stage ``name`` of the clock active at call time."""

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with stage(name):
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


@contextlib.contextmanager
def measuring(clock: StageClock) -> Iterator[StageClock]:
    """Make ``clock`` the active clock of this thread for the block."""
    token = _ACTIVE.set(clock)
    try:
        yield clock
    finally:
        _ACTIVE.reset(token)
