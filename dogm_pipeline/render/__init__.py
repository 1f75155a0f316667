"""Pictures of DOGMs and windows (no model, no torch): the colour code, BEV panels on metric
axes, the window figure and its animation, and ``dogm render STORE``.

- :mod:`~dogm_pipeline.render.colors`: the one owner of the DOGM colours, the motion wheel,
  the time colours and the instance colours.
- :mod:`~dogm_pipeline.render.bev_axes`: metric extent (forward up), ego box, forward arrow.
- :mod:`~dogm_pipeline.render.panels`: one panel per function, drawn onto an ``Axes``.
- :mod:`~dogm_pipeline.render.window_view`: one window of a store as numpy arrays.
- :mod:`~dogm_pipeline.render.window_figure`: the window figure and animation frames.
- :mod:`~dogm_pipeline.render.animation`: PNG, GIF and MP4 through matplotlib's writers.
- :mod:`~dogm_pipeline.render.windows`: :func:`render_store`, the command's library call.
"""

from dogm_pipeline.render.errors import RenderError
from dogm_pipeline.render.windows import RenderConfig, render_store

__all__ = ["RenderConfig", "RenderError", "render_store"]
