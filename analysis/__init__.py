"""Step-response metrics, tables, figures and the physical-limit bound.

- :mod:`~nnpid_cosim.analysis.metrics`: step metrics of one signal
  (docs/architecture.md section 6), a python-control-compatible mode;
- :mod:`~nnpid_cosim.analysis.registry`: the metric registry (name, unit, label, meaning)
  behind ``metrics.csv``, the tables, the sweep and its figures;
- :mod:`~nnpid_cosim.analysis.tables`: ``table1.md`` (the paper's Table 1 beside ours, and
  every scenario and joint) from a metrics table;
- :mod:`~nnpid_cosim.analysis.figures`: ``<scenario>_angles.png`` and ``<scenario>_errors.png``
  (matplotlib, Agg backend);
- :mod:`~nnpid_cosim.analysis.physical_limit`: the minimum move time T_min with |u| <= 5 V,
  an optimal control problem in CasADi/IPOPT;
- :mod:`~nnpid_cosim.analysis.tracking`: tracking, disturbance-recovery and control-effort
  metrics of sampled signals (RMS and largest error, peak deviation, recovery time, the
  total variation of u and the RMS of its change);
- :mod:`~nnpid_cosim.analysis.statistics`: bootstrap confidence intervals of medians, paired
  Wilcoxon signed-rank comparisons over seeds with the Holm correction, ``comparisons.csv``
  rows.
  It re-exports :mod:`~nnpid_cosim.analysis.paired` (intervals, tests, Holm, verdicts),
  :mod:`~nnpid_cosim.analysis.comparisons` (the rows) and uses
  :mod:`~nnpid_cosim.analysis.signed_rank` (scipy's signed-rank p-value, cached by key).

Only the metrics and the tracking metrics are imported here; the other modules load
matplotlib, CasADi or scipy.stats and are imported on first use
(``from nnpid_cosim.analysis.tables import build_table1``).
"""

from .metrics import StepMetrics, step_metrics, step_metrics_deg
from .registry import (
    METRICS,
    METRICS_CSV_COLUMNS,
    Metric,
    csv_row,
    metric_rows,
    trace_metrics_deg,
)
from .tracking import (
    TRACKING_CSV_COLUMNS,
    max_abs_error,
    peak_deviation,
    recovery_time,
    rms_du,
    rms_error,
    total_variation,
    tracking_row_deg,
)

__all__ = [
    "METRICS",
    "METRICS_CSV_COLUMNS",
    "Metric",
    "metric_rows",
    "StepMetrics",
    "csv_row",
    "step_metrics",
    "step_metrics_deg",
    "trace_metrics_deg",
    "TRACKING_CSV_COLUMNS",
    "max_abs_error",
    "peak_deviation",
    "recovery_time",
    "rms_du",
    "rms_error",
    "total_variation",
    "tracking_row_deg",
]
