"""``dogm benchmark``: the CPU forecasting benchmark, end to end and resumable.

A synthetic world with cameras, the camera model, stores with semantics ``none`` / ``lss``
/ ``gt``, the Table I rows and PredRNN trained with several seeds on the train scenes and
evaluated on the held-out val scenes along a step schedule (learning curves), copy-present,
and the report: mean and spread over seeds, the gain over copy-present, the moving-vehicle
metrics and the effects of velocity input and semantics source on them.
"""

from predictor.benchmark.config import SEMANTICS_SOURCES, BenchmarkConfig, BenchmarkLayout
from predictor.benchmark.stages import BenchmarkError, run_benchmark
from predictor.benchmark.summary import summarise, write_report

__all__ = [
    "SEMANTICS_SOURCES",
    "BenchmarkConfig",
    "BenchmarkError",
    "BenchmarkLayout",
    "run_benchmark",
    "summarise",
    "write_report",
]
