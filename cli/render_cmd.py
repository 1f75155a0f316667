"""``dogm render``: pictures of a store's windows, with a model's predictions given --run."""

from __future__ import annotations

from pathlib import Path

import typer

from cli.common import console, handle_errors


@handle_errors
def render_cmd(
    store: Path = typer.Argument(..., help="dogm-flow store (zarr v3) made by dogm preprocess."),
    out: Path = typer.Option(..., "--out", help="Folder of the pictures (created)."),
    scene: str | None = typer.Option(
        None, "--scene", help="Scene name; --window then counts within it (default: the store)."
    ),
    window: int | None = typer.Option(None, "--window", help="Window K (default 0)."),
    all_windows: bool = typer.Option(False, "--all", help="Every window of the scene or store."),
    fmt: str = typer.Option(
        "png", "--format", help="png (a figure), gif or mp4 (the 7 keyframes animated)."
    ),
    run: str | None = typer.Option(
        None, "--run", help="Run directory of dogm train (or copy-present): draw its predictions."
    ),
    samples: int = typer.Option(
        0, "--samples", help="With --run: K CVAE samples side by side (flow-guided runs)."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the samples."),
    dpi: int = typer.Option(100, "--dpi", help="Resolution of the pictures."),
    device: str = typer.Option("auto", "--device", help="With --run: auto, cpu or cuda[:i]."),
) -> None:
    """Draw windows: DOGM inputs, ground truth and flow on the 60 m grid (forward up)."""
    from dogm_pipeline.render import RenderConfig, render_store

    config = RenderConfig(
        out_dir=out, scene=scene, window=window, all_windows=all_windows, fmt=fmt, dpi=dpi
    )
    if run is None:
        if samples:
            raise typer.BadParameter("--samples needs --run", param_hint="--samples")
        written = render_store(store, config)
    else:
        from predictor.figures import PredictionRenderConfig, render_predictions

        prediction = PredictionRenderConfig(run=run, samples=samples, seed=seed, device=device)
        written = render_predictions(store, config, prediction)
    for path in written:
        console.print(f"wrote {path}", highlight=False)


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add ``dogm render``."""
    del bench_app
    app.command("render")(render_cmd)
