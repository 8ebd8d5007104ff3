"""Tracking, disturbance-rejection and control-effort metrics of sampled signals.

These are the metrics of the tasks that are not a single step (a small step, a point-to-point
move, sine tracking, a payload change while holding a pose): pure functions of sampled arrays,
one joint at a time. Every function works in the units of the signal it is given and returns
a value in those units (rad in, rad out; V in, V out; s for times). The conversion to the
``metrics.csv`` units happens once, at the edge, in :func:`tracking_row_deg`: angles (rad) are
converted to degrees there and nowhere else; voltages stay in V and times in s.

Definitions (``e[k] = y[k] - r[k]``, ``K`` samples, ``Δu[k] = u[k+1] - u[k]``):

- :func:`rms_error`: :math:`\\sqrt{\\frac1K\\sum_k e[k]^2}`;
- :func:`max_abs_error`: :math:`\\max_k |e[k]|`;
- :func:`peak_deviation`: :math:`\\max_{k:\\,t_k \\ge t_e} |e[k]|`, the largest error at or
  after an event at :math:`t_e` (a disturbance pulse, a payload change);
- :func:`recovery_time`: the time from :math:`t_e` until ``|e|`` last leaves the band
  :math:`|e| \\le \\beta A` (linearly interpolated), with :math:`\\beta` = 2 % and :math:`A` a
  stated reference amplitude (see below);
- :func:`total_variation`: :math:`TV(u) = \\sum_k |Δu[k]|`;
- :func:`rms_du`: :math:`\\sqrt{\\frac{1}{K-1}\\sum_k Δu[k]^2}`, per sample (the sample period
  is the controller's, ``nnpid_cosim.constants.STEP``; the value is not divided by it).

The recovery band of a hold task
    A task that holds a pose has no step from which a 2 % band could be taken. The band is
    therefore stated explicitly: ``amplitude`` is a reference amplitude in the signal's units
    and the band is ``band * amplitude`` (default 2 %). For the benchmark's hold tasks (the
    disturbance pulse and the payload change at ``q_ref``, reached by the step
    ``q0 -> q_ref``) the amplitude is the joint's step ``|q_ref - q0|``, so that recovery is
    measured in the same band as the step's settling time (``analysis.metrics``, 2 % of
    ``|r - y0|``). :func:`tracking_row_deg` takes ``amplitude`` in rad.

Examples
--------
>>> import numpy as np
>>> t = np.linspace(0.0, 2.0, 2001)        # 2 s at 1 ms
>>> y = 0.1 * np.sin(2 * np.pi * t)        # error of amplitude 0.1 about r = 0, 2 periods
>>> round(rms_error(y, 0.0), 4)            # about 0.1 / sqrt(2)
0.0707
>>> round(total_variation(y), 9)           # 4 x amplitude per period
0.8
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "rms_error",
    "max_abs_error",
    "peak_deviation",
    "recovery_time",
    "total_variation",
    "rms_du",
    "tracking_row_deg",
    "TRACKING_CSV_COLUMNS",
    "RECOVERY_BAND",
]

#: Half-width of the recovery band as a fraction of the stated reference amplitude.
RECOVERY_BAND: float = 0.02

#: The ``metrics.csv`` columns these metrics fill (NaN where a metric does not apply).
TRACKING_CSV_COLUMNS: tuple[str, ...] = (
    "rms_error_deg",
    "max_abs_error_deg",
    "peak_deviation_deg",
    "recovery_time_s",
    "tv_u_V",
    "rms_du_V",
)


def _signal(name: str, value: ArrayLike, *, min_len: int = 1) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 1-D array of numbers, got {value!r}") from exc
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array (one joint), got shape {arr.shape}")
    if arr.size < min_len:
        raise ValueError(f"{name} needs at least {min_len} sample(s), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ValueError(f"{name} must be finite; sample {bad} is {arr[bad]}")
    return arr


def _error(y: ArrayLike, r: ArrayLike) -> np.ndarray:
    y_arr = _signal("y", y)
    r_arr = np.asarray(r, dtype=float)
    if r_arr.ndim == 0:
        r_arr = np.full_like(y_arr, float(r_arr))
    r_arr = _signal("r", r_arr)
    if r_arr.shape != y_arr.shape:
        raise ValueError(
            f"r must be a scalar or have the shape of y {y_arr.shape}, got {r_arr.shape}"
        )
    return y_arr - r_arr


def _check_time(t: ArrayLike, n: int) -> np.ndarray:
    t_arr = _signal("t", t)
    if t_arr.size != n:
        raise ValueError(f"t must have one time per sample ({n}), got {t_arr.size}")
    if n > 1 and not np.all(np.diff(t_arr) > 0.0):
        raise ValueError("t must be strictly increasing (s)")
    return t_arr


def _check_positive(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def rms_error(y: ArrayLike, r: ArrayLike) -> float:
    """Root-mean-square tracking error :math:`\\sqrt{\\frac1K\\sum_k (y_k - r_k)^2}`.

    Parameters
    ----------
    y : array_like, shape (K,)
        Output samples (signal units, e.g. rad), on a uniform grid.
    r : float or array_like, shape (K,)
        Reference samples (same units as ``y``).

    Returns
    -------
    float
        The RMS error (units of ``y``).
    """
    e = _error(y, r)
    return float(np.sqrt(np.mean(e * e)))


def max_abs_error(y: ArrayLike, r: ArrayLike) -> float:
    """Largest absolute tracking error :math:`\\max_k |y_k - r_k|` (units of ``y``).

    Parameters
    ----------
    y : array_like, shape (K,)
        Output samples (signal units).
    r : float or array_like, shape (K,)
        Reference samples (same units).
    """
    return float(np.max(np.abs(_error(y, r))))


def peak_deviation(t: ArrayLike, y: ArrayLike, r: ArrayLike, t_event: float) -> float:
    """Largest deviation after an event, :math:`\\max_{t_k \\ge t_e} |y_k - r_k|`.

    Parameters
    ----------
    t : array_like, shape (K,)
        Sample times (s), strictly increasing.
    y : array_like, shape (K,)
        Output samples (signal units).
    r : float or array_like, shape (K,)
        Reference samples (same units).
    t_event : float
        Time of the event (s): the start of a disturbance, a payload change.

    Returns
    -------
    float
        The peak deviation (units of ``y``).

    Raises
    ------
    ValueError
        No sample at or after ``t_event``.
    """
    e = _error(y, r)
    t_arr = _check_time(t, e.size)
    after = t_arr >= float(t_event)
    if not np.any(after):
        raise ValueError(
            f"no sample at or after the event t_event = {t_event} s (the signal ends at "
            f"{t_arr[-1]} s)"
        )
    return float(np.max(np.abs(e[after])))


def recovery_time(
    t: ArrayLike,
    y: ArrayLike,
    r: ArrayLike,
    t_event: float,
    *,
    amplitude: float,
    band: float = RECOVERY_BAND,
) -> float:
    """Time from an event until the error is back, for good, inside the band.

    The band is :math:`|y - r| \\le \\beta A` with :math:`\\beta` = ``band`` (2 %) and
    :math:`A` = ``amplitude``, a stated reference amplitude (for a hold task reached by a
    step, the step's size; see the module docstring). The recovery time is
    :math:`t^* - t_e`, where :math:`t^*` is the last time after :math:`t_e` at which ``|e|``
    leaves the band, interpolated linearly between the two samples around the exit. It is
    0 when ``|e|`` stays inside the band from the event on, and NaN when the last sample is
    outside the band (the signal never recovers within the record).

    Parameters
    ----------
    t : array_like, shape (K,)
        Sample times (s), strictly increasing.
    y : array_like, shape (K,)
        Output samples (signal units).
    r : float or array_like, shape (K,)
        Reference samples (same units).
    t_event : float
        Time of the event (s).
    amplitude : float
        Reference amplitude A (signal units), positive.
    band : float
        Half-width of the band as a fraction of ``amplitude`` (dimensionless, default 0.02).

    Returns
    -------
    float
        The recovery time (s), or NaN if the record ends outside the band.
    """
    e = _error(y, r)
    t_arr = _check_time(t, e.size)
    half_width = _check_positive("band", band) * _check_positive("amplitude", amplitude)
    t_e = float(t_event)
    after = np.flatnonzero(t_arr >= t_e)
    if after.size == 0:
        raise ValueError(
            f"no sample at or after the event t_event = {t_event} s (the signal ends at "
            f"{t_arr[-1]} s)"
        )
    ea, ta = np.abs(e[after]), t_arr[after]
    outside = np.flatnonzero(ea > half_width)
    if outside.size == 0:
        return 0.0
    k = int(outside[-1])
    if k == ea.size - 1:
        return math.nan
    # |e| crosses the band edge between samples k (outside) and k + 1 (inside)
    frac = (ea[k] - half_width) / (ea[k] - ea[k + 1])
    return float(ta[k] + frac * (ta[k + 1] - ta[k]) - t_e)


def total_variation(u: ArrayLike) -> float:
    """Total variation of a command, :math:`TV(u) = \\sum_k |u_{k+1} - u_k|`.

    Parameters
    ----------
    u : array_like, shape (K,)
        Command samples (V for the drive command).

    Returns
    -------
    float
        The total variation (units of ``u``); 0 for a single sample.
    """
    u_arr = _signal("u", u)
    return float(np.sum(np.abs(np.diff(u_arr))))


def rms_du(u: ArrayLike) -> float:
    """RMS of the sample-to-sample change, :math:`\\sqrt{\\frac{1}{K-1}\\sum_k Δu_k^2}`.

    Parameters
    ----------
    u : array_like, shape (K,), K >= 2
        Command samples (V), one per controller period.

    Returns
    -------
    float
        The RMS change per sample (units of ``u``, V), not divided by the sample period.
    """
    du = np.diff(_signal("u", u, min_len=2))
    return float(np.sqrt(np.mean(du * du)))


def tracking_row_deg(
    t: ArrayLike,
    q: ArrayLike,
    q_ref: ArrayLike,
    u: ArrayLike,
    *,
    t_event: float | None = None,
    amplitude: float | None = None,
    band: float = RECOVERY_BAND,
) -> Mapping[str, float]:
    """The :data:`TRACKING_CSV_COLUMNS` of one joint, angles converted to degrees here.

    Parameters
    ----------
    t : array_like, shape (K,)
        Sample times (s).
    q, q_ref : array_like, shape (K,) (``q_ref`` may be a scalar)
        Joint angle and its reference (rad).
    u : array_like, shape (K,)
        Drive command (V).
    t_event : float, optional
        Time of the disturbance or payload change (s). Without it ``peak_deviation_deg`` and
        ``recovery_time_s`` are NaN (they do not apply).
    amplitude : float, optional
        Reference amplitude of the recovery band (rad), required with ``t_event``.
    band : float
        Recovery band as a fraction of ``amplitude`` (default 2 %).

    Returns
    -------
    dict
        ``rms_error_deg``, ``max_abs_error_deg``, ``peak_deviation_deg`` (deg),
        ``recovery_time_s`` (s), ``tv_u_V``, ``rms_du_V`` (V).
    """
    deg = math.degrees(1.0)
    row = {
        "rms_error_deg": deg * rms_error(q, q_ref),
        "max_abs_error_deg": deg * max_abs_error(q, q_ref),
        "peak_deviation_deg": math.nan,
        "recovery_time_s": math.nan,
        "tv_u_V": total_variation(u),
        "rms_du_V": rms_du(u),
    }
    if t_event is not None:
        if amplitude is None:
            raise ValueError("amplitude (rad) is required with t_event: it sets the 2 % band")
        row["peak_deviation_deg"] = deg * peak_deviation(t, q, q_ref, t_event)
        row["recovery_time_s"] = recovery_time(t, q, q_ref, t_event, amplitude=amplitude, band=band)
    return row
