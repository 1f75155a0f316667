"""Figures of a model's predictions (the paper's Fig. 3) drawn with :mod:`dogm_pipeline.render`.

- :mod:`~predictor.figures.prediction_view`: a window as the loader serves it, and the
  model's deterministic prediction and CVAE samples of it, as numpy arrays.
- :mod:`~predictor.figures.prediction_figure`: the figure and the animation frames.
- :mod:`~predictor.figures.render`: :func:`render_predictions`, ``dogm render --run``.
"""

from predictor.figures.render import PredictionRenderConfig, render_predictions

__all__ = ["PredictionRenderConfig", "render_predictions"]
