"""The metric registry: every per-joint metric of a run, written once.

Each :class:`Metric` has its column name (with the unit in it, as in ``metrics.csv``), its
unit, a short table heading, an axis label, what it means and a number format. The tables
(:mod:`~nnpid_cosim.analysis.tables`), the sweep's store, summary and figures
(:mod:`nnpid_cosim.experiments.sweep`) and :func:`metric_rows` all read :data:`METRICS`; a
new metric is one more entry below, and a run where it does not apply stores NaN.

:func:`trace_metrics_deg` measures a multi-joint trace given in radians; :func:`metric_rows`
gives the four rows of one closed-loop run (the ``metrics.csv`` rows without the run's
keys), its tracking metrics passed in (the experiments know which apply to a task:
:func:`nnpid_cosim.experiments.tasks.run_rows`); :func:`csv_row` the metric columns of one
joint.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..constants import N_JOINTS
from .metrics import StepMetrics, step_metrics_deg

__all__ = [
    "Metric",
    "METRICS",
    "METRICS_CSV_COLUMNS",
    "DIAGNOSTIC_COLUMNS",
    "controller_diagnostic_rows",
    "csv_row",
    "metric_rows",
    "trace_metrics_deg",
]


@dataclass(frozen=True)
class Metric:
    """One per-joint metric of a run.

    Attributes
    ----------
    name : str
        Column name in ``metrics.csv``, the store and the summaries (unit suffixed).
    unit : str
        Its unit (``"deg"``, ``"s"``, ``"%"``, ``"deg s"``, ``"V"``, ``"1"``).
    heading : str
        Short column heading of the tables.
    label : str
        Axis label of the figures, with the unit.
    meaning : str
        What it is, in one sentence.
    fmt : str
        Number format of the tables (``"{:.3f}"``).
    value : callable or None
        ``value(m)``: the metric of one joint's :class:`StepMetrics` in degrees; None for a
        tracking metric, measured from the traces by
        :func:`nnpid_cosim.experiments.tasks.tracking_metric_rows` (NaN where it does not apply).
    """

    name: str
    unit: str
    heading: str
    label: str
    meaning: str
    fmt: str
    value: Callable[[StepMetrics], float] | None


_BUILTIN = (
    Metric("e_ss_deg", "deg", "e_ss (deg)", "steady-state error e_ss (deg)",
           "|r - mean of y over the last 0.5 s|", "{:.3f}", lambda m: m.e_ss),
    Metric("peak_time_s", "s", "Tp (s)", "peak time Tp (s)",
           "time of the largest excursion towards and past the target", "{:.3f}",
           lambda m: m.peak_time),
    Metric("settling_time_s", "s", "Ts (s)", "2 % settling time Ts (s)",
           "last exit from the band of 2 % of the step", "{:.3f}", lambda m: m.settling_time),
    Metric("overshoot_pct", "%", "%OS", "overshoot %OS (%)",
           "peak past the target, in % of the step", "{:.2f}", lambda m: m.overshoot_pct),
    Metric("rise_time_s", "s", "Tr (s)", "10-90 % rise time Tr (s)",
           "time from 10 % to 90 % of the step", "{:.3f}", lambda m: m.rise_time),
    Metric("iae_deg_s", "deg s", "IAE (deg s)", "IAE (deg s)",
           "integral of |r - y| over the run", "{:.3f}", lambda m: m.iae),
    Metric("max_abs_u_V", "V", "max abs u (V)", "peak |u| (V)",
           "largest drive command magnitude", "{:.2f}", lambda m: m.max_abs_u),
    Metric("saturated_frac", "1", "saturated", "time at the 5 V limit (fraction of the run)",
           "fraction of the run with |u| at the drive limit", "{:.3f}",
           lambda m: m.saturated_frac),
    # tracking metrics (nnpid_cosim.experiments.tasks.TASK_METRICS says where each applies)
    Metric("rms_error_deg", "deg", "RMS e (deg)", "RMS tracking error (deg)",
           "root mean square of r - y over the run", "{:.3f}", None),
    Metric("max_abs_error_deg", "deg", "max abs e (deg)", "largest tracking error (deg)",
           "largest |r - y| over the run", "{:.3f}", None),
    Metric("peak_deviation_deg", "deg", "peak dev (deg)", "peak deviation after the event (deg)",
           "largest |r - y| from the disturbance or payload change on", "{:.3f}", None),
    Metric("recovery_time_s", "s", "Trec (s)", "recovery time (s)",
           "from the event to the last exit from the 2 % band", "{:.3f}", None),
    Metric("tv_u_V", "V", "TV(u) (V)", "total variation of u (V)",
           "sum of |u[k+1] - u[k]| over the run", "{:.2f}", None),
    Metric("rms_du_V", "V", "RMS du (V)", "RMS of the command change per sample (V)",
           "root mean square of u[k+1] - u[k]", "{:.4f}", None),
    # the repeated-steps task: the IAE of each of its five moves (learning curves)
    *(Metric(f"iae_move{i}_deg_s", "deg s", f"IAE move {i} (deg s)",
             f"IAE of move {i} (deg s)", f"integral of |r - y| over move {i} of the "
             "repeated-steps task", "{:.3f}", None) for i in range(1, 6)),
    # diagnostics of the learners (not compared: they describe how a controller learns)
    Metric("critic_share", "1", "critic share", "critic's share of the innovation",
           "RMS of the critic's part of the filter innovation over the RMS of the whole "
           "innovation (NNPID-AC; NaN for controllers without a critic)", "{:.3f}", None),
    Metric("negative_kp_time_s", "s", "Kp<0 (s)", "time with an effective Kp < 0 (s)",
           "time during which the effective proportional gain is negative (positive "
           "feedback)", "{:.3f}", None),
)  # fmt: skip

#: Every metric, by column name, in column order.
METRICS: dict[str, Metric] = {m.name: m for m in _BUILTIN}

#: The per-run metric columns of ``metrics.csv``, in order (the keys of :data:`METRICS`).
METRICS_CSV_COLUMNS: tuple[str, ...] = tuple(METRICS)

#: The diagnostic columns: measured per run and joint like the metrics, but describing how a
#: learner learns rather than how well it controls; not compared between controllers.
DIAGNOSTIC_COLUMNS: tuple[str, ...] = ("critic_share", "negative_kp_time_s")


def _finite_or_nan(value: Any) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return float("nan")
    return value if math.isfinite(value) else float("nan")


def csv_row(metrics: StepMetrics) -> dict[str, float]:
    """The metric columns of one joint's metrics, in the order of :data:`METRICS`.

    ``metrics`` must already be in degrees (from :func:`step_metrics_deg` or
    :func:`trace_metrics_deg`); each value in the unit of its :class:`Metric`. The tracking
    metrics (``value`` None) are NaN here: :func:`run_rows` measures them from the traces.
    """
    nan = float("nan")
    return {
        name: nan if m.value is None else float(m.value(metrics)) for name, m in METRICS.items()
    }


def trace_metrics_deg(
    t: ArrayLike,
    r: ArrayLike,
    q: ArrayLike,
    u: ArrayLike | None = None,
    *,
    q0: ArrayLike | None = None,
    **options: object,
) -> list[StepMetrics]:
    """Per-joint metrics (in degrees) of a multi-joint trace given in radians.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times (s).
    r : array_like, shape (N, J) or (J,)
        Reference angles (rad); the target of joint j is the last row ``r[-1, j]``.
    q : array_like, shape (N, J)
        Joint angles (rad).
    u : array_like, shape (N, J), optional
        Drive commands (V).
    q0 : array_like, shape (J,), optional
        Initial angles (rad); default ``q[0]``.
    **options
        Keyword options of :func:`~nnpid_cosim.analysis.metrics.step_metrics`.

    Returns
    -------
    list of StepMetrics
        One per joint, in degrees (see :func:`step_metrics_deg`).
    """
    q_arr = np.asarray(q, dtype=float)
    if q_arr.ndim != 2:
        raise ValueError(f"q must have shape (N, J), got {q_arr.shape}")
    n, n_joints = q_arr.shape
    r_arr = np.asarray(r, dtype=float)
    if r_arr.ndim == 1:
        r_arr = np.broadcast_to(r_arr, (n, r_arr.size))
    if r_arr.shape != q_arr.shape:
        raise ValueError(f"r must have shape {q_arr.shape} or ({n_joints},), got {r_arr.shape}")
    u_arr = None if u is None else np.asarray(u, dtype=float)
    if u_arr is not None and u_arr.shape != q_arr.shape:
        raise ValueError(f"u must have shape {q_arr.shape}, got {u_arr.shape}")
    q0_arr = None if q0 is None else np.asarray(q0, dtype=float).reshape(-1)
    if q0_arr is not None and q0_arr.size != n_joints:
        raise ValueError(f"q0 must have {n_joints} elements, got {q0_arr.size}")
    return [
        step_metrics_deg(
            t,
            q_arr[:, j],
            float(r_arr[-1, j]),
            y0_rad=None if q0_arr is None else float(q0_arr[j]),
            u=None if u_arr is None else u_arr[:, j],
            **options,
        )
        for j in range(n_joints)
    ]


def controller_diagnostic_rows(
    time: ArrayLike, signals: Any, n_joints: int = N_JOINTS
) -> list[dict]:
    """The :data:`DIAGNOSTIC_COLUMNS` of one run from its logged controller signals.

    Parameters
    ----------
    time : array_like (N,)
        Sample times (s).
    signals : mapping or None
        The run's recorded signals (:class:`~nnpid_cosim.diagram.SimulationResult`):
        ``controller.kp`` (V/rad), ``controller.nu`` and ``controller.nu_critic`` (V), each
        (N, J), where the controller logs them.
    n_joints : int
        Number of joints J.

    Returns
    -------
    list of dict
        Per joint: ``critic_share`` :math:`= \\sqrt{\\sum_k c_k^2} / \\sqrt{\\sum_k \\nu_k^2}`
        with :math:`c_k` the critic's part of the innovation :math:`\\nu_k` (NaN without
        them, or when :math:`\\nu \\equiv 0`); ``negative_kp_time_s`` the time with
        ``kp < 0``, :math:`h \\cdot \\#\\{k: K_{p,k} < 0\\}` with h the sample spacing (s;
        NaN for a controller that does not log its gains).
    """
    nan = float("nan")
    rows = [{"critic_share": nan, "negative_kp_time_s": nan} for _ in range(n_joints)]
    t = np.asarray(time, dtype=float)
    if signals is None or t.size < 2:
        return rows

    def logged(name: str) -> np.ndarray | None:
        try:
            present = name in signals
        except TypeError:
            return None
        return np.asarray(signals[name], dtype=float).reshape(t.size, -1) if present else None

    h = float(np.median(np.diff(t)))
    kp, nu, part = (logged(f"controller.{k}") for k in ("kp", "nu", "nu_critic"))
    for j in range(n_joints):
        if kp is not None:
            rows[j]["negative_kp_time_s"] = h * float(np.count_nonzero(kp[:, j] < 0.0))
        if nu is not None and part is not None:
            total = float(np.sqrt(np.sum(nu[:, j] ** 2)))
            critic = float(np.sqrt(np.sum(part[:, j] ** 2)))
            rows[j]["critic_share"] = critic / total if total > 0.0 else nan
    return rows


def metric_rows(
    run: Any,
    tracking: Callable[..., Sequence[Mapping[str, float]]] | None = None,
    not_applicable: Iterable[str] = (),
) -> list[dict[str, Any]]:
    """The four per-joint rows of one closed-loop run: ``joint``, the metrics, ``diverged``.

    Parameters
    ----------
    run : object
        The run's arrays: ``time`` (N,) s, ``r`` and ``q`` (N, 4) rad, ``u`` (N, 4) V,
        ``diverged`` (bool), and optionally ``tau_d`` (N, 4) N m and ``signals`` (the
        logged controller diagnostics); a
        :class:`~nnpid_cosim.experiments.scenarios.ScenarioRun` has them.
    tracking : callable, optional
        ``tracking(time, r, q, u, tau_d=...)`` -> one dict of tracking metrics per joint
        (what applies to the run's task; called only for a run that has at least two samples
        and did not diverge). None: the tracking metrics are NaN.
    not_applicable : iterable of str
        Metric columns that do not suit the run's task, set to NaN.

    Metrics follow :func:`step_metrics_deg` (degrees, seconds, percent, volts), the target of
    joint j being ``r[-1, j]`` and the start ``q[0, j]``. A diverged run's metrics are NaN: a
    partial trace has no steady state. So is a metric that does not apply to the run
    (non-finite). :func:`nnpid_cosim.experiments.tasks.run_rows` gives the rows of a
    scenario's run with its task's tracking metrics.
    """
    nan = dict.fromkeys(METRICS, float("nan"))
    rows = []
    n_joints = np.shape(run.q)[1] if np.ndim(run.q) == 2 else N_JOINTS
    measured = not run.diverged and len(run.time) >= 2
    tracked = (
        tracking(run.time, run.r, run.q, run.u, tau_d=getattr(run, "tau_d", None))
        if measured and tracking is not None
        else [{} for _ in range(n_joints)]
    )
    blank = dict.fromkeys(not_applicable, float("nan"))
    learning = controller_diagnostic_rows(run.time, getattr(run, "signals", None), n_joints)
    for j in range(n_joints):
        values = dict(nan)
        if measured:
            m = step_metrics_deg(
                run.time, run.q[:, j], float(run.r[-1, j]), y0_rad=float(run.q[0, j]),
                u=run.u[:, j],
            )  # fmt: skip
            values.update(csv_row(m))
            values.update(tracked[j])
            values.update(blank)
        values.update(learning[j])  # also of a diverged run: how it learned up to the stop
        rows.append(
            {
                "joint": j + 1,
                **{k: _finite_or_nan(v) for k, v in values.items()},
                "diverged": bool(run.diverged),
            }
        )
    return rows
