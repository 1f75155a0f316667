"""Independent tasks (one scene each) run in this process or on a Dask cluster, their
outcomes yielded as they complete.

A task is a picklable top-level function of a picklable argument returning a small result
(metadata: the arrays go to the store, never over the network). On a cluster the tasks are
``Client.map(pure=False)`` with one key per scene and come back through ``as_completed``. A
worker that dies while it runs a task makes the scheduler rerun it on another worker, up to
its ``allowed-failures`` (:attr:`ClusterConfig.retries`), then the task fails with
``KilledWorker``: whatever a task writes must be safe to write again. Client.map's own
``retries`` (reruns of a task that raised) is not used: the scene functions turn their
errors into results, and a scene that fails on its data fails again on a rerun.

Progress events of a task (``put((kind, scene, ...))`` on its ``progress`` object) reach
the client through the scheduler's event log, on a topic of this run.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
import uuid
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Generic, TypeVar

if TYPE_CHECKING:
    from distributed import Client, Future

T = TypeVar("T")
R = TypeVar("R")

#: the worker name of tasks run in this process
IN_PROCESS = "this process"
#: a worker sends at most one sweep event per scene in this interval (the scheduler keeps
#: every event of a topic: 400 sweeps x 850 scenes would be a lot of messages)
EVENT_INTERVAL_S = 0.5

#: (worker, (kind, scene, ...)): a progress event and the worker that sent it
EventHandler = Callable[[str, tuple[Any, ...]], None]


@dataclass(frozen=True, kw_only=True)
class TaskOutcome(Generic[R]):
    """How one task ended.

    Attributes:
        name: the task's scene.
        result: what the task returned; None when it raised or its workers kept dying.
        worker: address of the worker that ran it (last), ``this process`` or ``""``.
        worker_deaths: times a worker died while running it (each time it was rerun, up to
            the allowed failures).
        error: the error's first line when ``result`` is None.
    """

    name: str
    result: R | None
    worker: str = ""
    worker_deaths: int = 0
    error: str = ""


class DirectProgress:
    """``put()`` of a task run in this process: straight to the handler."""

    def __init__(self, handler: EventHandler | None) -> None:
        self.handler = handler

    def put(self, event: tuple[Any, ...]) -> None:
        if self.handler is not None:
            self.handler(IN_PROCESS, tuple(event))


@dataclass(frozen=True)
class WorkerProgress:
    """``put()`` of a task run on a Dask worker: logged as an event of ``topic`` (sweep
    events throttled to one per :data:`EVENT_INTERVAL_S` and scene)."""

    topic: str

    def put(self, event: tuple[Any, ...]) -> None:
        from distributed import get_worker

        try:
            worker = get_worker()
        except ValueError:  # not on a worker (called directly): nobody listens
            return
        kind, scene = event[0], event[1]
        if kind in ("sweep", "window"):
            key = (self.topic, kind, scene)
            now = time.monotonic()
            with _SENT_LOCK:
                if event[2] == event[3]:  # the last one always goes
                    _SENT.pop(key, None)
                elif now - _SENT.get(key, 0.0) < EVENT_INTERVAL_S:
                    return
                else:
                    _SENT[key] = now
        worker.log_event(self.topic, [worker.address, *event])


_SENT: dict[tuple[str, str, str], float] = {}
_SENT_LOCK = threading.Lock()


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def _task_facts_function() -> Callable[..., dict[str, dict[str, Any]]]:
    # nested, so that cloudpickle sends its code: a scheduler need not have this package
    def task_facts(dask_scheduler: Any, keys: list[str]) -> dict[str, dict[str, Any]]:
        """On the scheduler: who ran each task and how often its worker died."""
        out: dict[str, dict[str, Any]] = {}
        for key in keys:
            ts = dask_scheduler.tasks.get(key)
            if ts is None:
                continue
            out[key] = {
                "worker_deaths": int(ts.suspicious),
                "who_has": sorted(ws.address for ws in ts.who_has or ()),
                "erred_on": sorted(getattr(ts, "erred_on", None) or ()),
            }
        return out

    return task_facts


class TaskRunner:
    """Runs tasks in this process (``client`` None) or on the client's cluster.

    Args:
        client: a connected Dask client, or None.
        on_event: called in the calling thread with ``(worker, event)`` for every progress
            event of a task (between outcomes).
    """

    def __init__(self, client: Client | None, on_event: EventHandler | None = None) -> None:
        self.client = client
        self.on_event = on_event
        self._events: queue.SimpleQueue[tuple[str, tuple[Any, ...]]] = queue.SimpleQueue()
        self.progress: DirectProgress | WorkerProgress
        if client is None:
            self.progress = DirectProgress(on_event)
        else:
            self.progress = WorkerProgress(f"dogm-progress-{uuid.uuid4().hex}")
            client.subscribe_topic(self.progress.topic, self._receive)

    def _receive(self, event: tuple[float, Any]) -> None:
        # runs in the client's event-loop thread: hand over to the calling thread
        worker, *rest = event[1]
        self._events.put((str(worker), tuple(rest)))

    def _pump(self) -> None:
        while True:
            try:
                worker, event = self._events.get_nowait()
            except queue.Empty:
                return
            if self.on_event is not None:
                self.on_event(worker, event)

    def run(
        self, fn: Callable[[T], R], tasks: Sequence[T], names: Sequence[str], *, label: str
    ) -> Generator[TaskOutcome[R], None, None]:
        """Outcomes of ``fn(task)`` for every task, in the order they complete; tasks not
        yet finished are cancelled when the caller stops iterating (use
        ``contextlib.closing``). ``label`` prefixes the task keys (shown on the dashboard).
        """
        if self.client is None:
            for task, name in zip(tasks, names, strict=True):
                yield TaskOutcome(name=name, result=fn(task), worker=IN_PROCESS)
            return
        from distributed import as_completed

        client = self.client
        run_id = uuid.uuid4().hex[:8]
        keys = [f"{label}-{name}-{run_id}" for name in names]
        by_key = dict(zip(keys, names, strict=True))
        task_facts = _task_facts_function()
        futures = client.map(fn, tasks, key=keys, pure=False)
        pending = as_completed(futures)
        try:
            while not pending.is_empty():
                batch = pending.next_batch(block=False)
                self._pump()
                if not batch:
                    time.sleep(0.1)
                    continue
                facts = client.run_on_scheduler(task_facts, keys=[f.key for f in batch])
                for future in batch:
                    outcome = _outcome(future, by_key[future.key], facts.get(future.key, {}))
                    future.release()
                    self._pump()
                    yield outcome
        finally:
            with contextlib.suppress(Exception):
                client.cancel([f for f in futures if not f.done()])
            self._pump()


def _outcome(future: Future, name: str, facts: dict[str, Any]) -> TaskOutcome[Any]:
    from distributed import KilledWorker

    deaths = int(facts.get("worker_deaths", 0))
    if future.status == "finished":
        who = facts.get("who_has") or [""]
        return TaskOutcome(name=name, result=future.result(), worker=who[0], worker_deaths=deaths)
    if future.status == "cancelled":
        return TaskOutcome(
            name=name,
            result=None,
            worker_deaths=deaths,
            error="cancelled: the scheduler lost it (restarted or unreachable); rerun to resume",
        )
    exc = future.exception()
    if isinstance(exc, KilledWorker):
        worker = str(getattr(exc.last_worker, "address", ""))
        return TaskOutcome(
            name=name,
            result=None,
            worker=worker,
            worker_deaths=deaths or exc.allowed_failures + 1,
            error=f"{deaths or exc.allowed_failures + 1} workers died while running it (killed, "
            "or out of memory: see the worker logs); rerun to resume, with more --memory per "
            "worker if memory is short",
        )
    erred = facts.get("erred_on") or [""]
    return TaskOutcome(
        name=name, result=None, worker=erred[0], worker_deaths=deaths, error=_first_line(exc)
    )
