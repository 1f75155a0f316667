"""Shared pieces of the CLI: consoles, the --verbose flag and one-line error reporting."""

from __future__ import annotations

import functools
import logging
import os
import traceback
from collections.abc import Callable
from typing import Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape

from data_schemas.errors import DogmFlowError

console = Console()
err_console = Console(stderr=True)

F = TypeVar("F", bound=Callable[..., Any])


class _State:
    verbose: bool = False


state = _State()


def setup_logging(verbose: bool) -> None:
    """Send library log records (warnings, or everything with --verbose) to stderr via rich."""
    from rich.logging import RichHandler

    root = logging.getLogger()
    if not any(isinstance(h, RichHandler) for h in root.handlers):
        root.addHandler(RichHandler(console=err_console, show_path=False, show_time=False))
    root.setLevel(logging.INFO if verbose else logging.WARNING)
    # dask sets its loggers to INFO when it is imported (here and in every worker process it
    # spawns, which inherit the environment): the scheduler and nanny chatter only with -v
    level = "info" if verbose else "warning"
    os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", level)
    logging.getLogger("distributed").setLevel(level.upper())


#: Errors that mean bad input or bad state: reported in one line, exit code 1. OSError
#: covers a full disk, a read-only folder or a file in the way wherever a library call
#: did not name it itself.
USER_ERRORS: tuple[type[BaseException], ...] = (DogmFlowError, OSError)
#: torch re-raises an error of a DataLoader worker with the worker's traceback in its message
_WORKER_TRACEBACK = "\nOriginal Traceback"


def one_line(exc: BaseException) -> str:
    """The message of a user error on one line: a DataLoader worker's traceback is cut to the
    original error's message, and an OS error says what happened to which file."""
    text = str(exc)
    if _WORKER_TRACEBACK in text:
        last = text.rstrip().splitlines()[-1]
        text = last.split(": ", 1)[1] if ": " in last else last
    elif isinstance(exc, OSError) and not isinstance(exc, DogmFlowError):
        reason = exc.strerror or text or type(exc).__name__
        text = f"{reason}: {exc.filename}" if exc.filename else reason
    return " ".join(text.split()) if "\n" in text else text


def handle_errors(fn: F) -> F:
    """Turn user errors into one red line and exit code 1; a traceback only with --verbose."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except USER_ERRORS as exc:
            if state.verbose:
                err_console.print(traceback.format_exc(), markup=False, highlight=False)
            err_console.print(
                f"[bold red]error:[/] {escape(one_line(exc))}", highlight=False, soft_wrap=True
            )
            raise typer.Exit(code=1) from None

    return wrapper  # type: ignore[return-value]
