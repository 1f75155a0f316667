"""HTML evaluation reports: plots of the metric results and the tables, readable offline.

- :mod:`~predictor.report.plots`: PR curves per horizon, IoU / AUC and EPE against the
  horizon, retention bars; one or many runs.
- :mod:`~predictor.report.html_page`: a self-contained page (no server, no network).
- :mod:`~predictor.report.writer`: :func:`write_evaluation_report` (``dogm evaluate
  --report``) and :func:`write_ablation_report` (``dogm ablation``).
"""

from predictor.report.writer import (
    REPORT_PAGE,
    write_ablation_report,
    write_evaluation_report,
    write_report,
)

__all__ = ["REPORT_PAGE", "write_ablation_report", "write_evaluation_report", "write_report"]
