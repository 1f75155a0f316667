"""The ``dogm`` command: a thin typer app; each command module registers its commands."""

from __future__ import annotations

import typer

from cli import common

app = typer.Typer(
    name="dogm",
    help="Dynamic occupancy grid maps and flow-guided motion prediction on nuScenes.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
bench_app = typer.Typer(help="Benchmarks that print numbers.", no_args_is_help=True)
app.add_typer(bench_app, name="bench")


@app.callback()
def _root(
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Show tracebacks on errors."),
) -> None:
    common.state.verbose = verbose
    common.setup_logging(verbose)


def _register_all() -> None:
    # Imported here so that each module stays independent; every module exposes register().
    from cli import (
        benchmark_cmd,
        demo_cmd,
        filter_cmd,
        info_cmd,
        lss_cmd,
        predictor_cmd,
        render_cmd,
        store_cmd,
        synth_cmd,
    )

    modules = (
        synth_cmd,
        info_cmd,
        filter_cmd,
        store_cmd,
        lss_cmd,
        predictor_cmd,
        render_cmd,
        demo_cmd,
        benchmark_cmd,
    )
    for module in modules:
        module.register(app, bench_app)


_register_all()


def main() -> None:
    """Console-script entry point."""
    app()
