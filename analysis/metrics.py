"""Step-response metrics of one sampled signal (docs/architecture.md section 6).

The default mode, ``mode="stepinfo"``, follows MATLAB's ``stepinfo(y, t, yfinal, yinit)``
conventions with ``yfinal = r`` (the target) and ``yinit = y0`` (the initial value): every
threshold is measured relative to the step ``r - y0``, threshold crossings are interpolated
linearly between samples, and the settling band is 2 % of ``|r - y0|``. It works for
responses that start away from zero, that go downwards and whose target is zero.

``mode="python-control"`` reproduces ``control.step_info`` (python-control 0.10) on a time
series with ``final_output=r``: thresholds relative to ``r`` measured from zero (``y0`` is
ignored), the first *sample* at or past a threshold (no interpolation), a band of 2 % of
``|r|``, overshoot relative to ``r`` and the peak time at the first maximum of ``|y|``.
``control.step_info`` silently replaces a zero ``final_output`` by the last sample (it tests
the number's truthiness); this mode instead reports the threshold metrics as NaN with a reason,
because thresholds relative to a zero final value are undefined.

Everything is computed in the signal's own units (rad in, rad out; s for times; % for the
overshoot). :func:`step_metrics_deg` takes radians and reports angles in degrees; the
metric registry (:mod:`~nnpid_cosim.analysis.registry`) names the ``metrics.csv`` columns
and measures multi-joint traces.

Examples
--------
>>> import numpy as np
>>> t = np.linspace(0.0, 10.0, 10001)
>>> y = 1.0 - np.exp(-t)                      # first-order step, time constant 1 s
>>> m = step_metrics(t, y, r=1.0)
>>> round(m.rise_time, 4)                     # ln(9) s
2.1972
>>> round(m.settling_time, 4)                 # ln(50) s
3.912
>>> m.overshoot_pct
0.0
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from nnpid_cosim.constants import U_MAX

from .step_features import (
    _actuator,
    _as_1d,
    _band_entry_time,
    _band_exit_time,
    _check_scalar,
    _check_signals,
    _first_crossing_up,
    _parabolic_peak,
    _steady_state_mean,
    _trapezoid,
)

__all__ = [
    "StepMetrics",
    "step_metrics",
    "step_metrics_deg",
    "MODES",
]

#: The supported metric conventions.
MODES: tuple[str, ...] = ("stepinfo", "python-control")

_NAN = float("nan")


@dataclass(frozen=True)
class StepMetrics:
    """Step-response metrics of one signal; every value is in the signal's units.

    Attributes
    ----------
    e_ss : float
        Steady-state error ``|r - mean(y over the last ss_window s)|`` (signal units).
    peak_time : float
        Time of the maximum of ``sgn(r - y0) * y`` (s). When the overshoot is 0 it is the time
        the response first enters the settling band instead (see ``notes``).
    settling_time : float
        Last time ``|y - r|`` leaves the band ``band * |r - y0|`` (s); NaN if never settled.
    overshoot_pct : float
        ``100 * max(0, max sgn(r - y0)(y - r)) / |r - y0|`` (%).
    undershoot_pct : float
        ``100 * max(0, max -sgn(r - y0)(y - y0)) / |r - y0|`` (%): how far the response
        first moves the wrong way.
    rise_time : float
        Time from 10 % to 90 % of the way from ``y0`` to ``r`` (s).
    peak_value : float
        The signal value at the peak (signal units).
    iae : float
        Integral of ``|r - y|`` over the record, trapezoidal (signal units * s).
    ise : float
        Integral of ``(r - y)**2`` over the record, trapezoidal (signal units**2 * s).
    max_abs_u : float
        Peak ``|u|`` (V); NaN when no ``u`` was given.
    saturated_frac : float
        Fraction of the record's duration with ``|u| >= u_max`` (zero-order hold: sample k
        counts for ``t[k+1] - t[k]``); NaN when no ``u`` was given.
    y0, r : float
        The initial value and the target used (signal units).
    mode : str
        ``"stepinfo"`` or ``"python-control"``.
    notes : tuple of str
        One line per metric that is NaN or computed by a fallback rule, prefixed with the
        metric's name (``"settling_time: never settles ..."``).
    """

    e_ss: float
    peak_time: float
    settling_time: float
    overshoot_pct: float
    undershoot_pct: float
    rise_time: float
    peak_value: float
    iae: float
    ise: float
    max_abs_u: float
    saturated_frac: float
    y0: float
    r: float
    mode: str = "stepinfo"
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def settled(self) -> bool:
        """True when the settling time is finite."""
        return math.isfinite(self.settling_time)

    def note_for(self, name: str) -> str | None:
        """Return the note about metric ``name`` (without the prefix), or None."""
        prefix = f"{name}: "
        for note in self.notes:
            if note.startswith(prefix):
                return note[len(prefix) :]
        return None

    def as_dict(self) -> dict[str, float | str]:
        """Return the metrics as a flat dict; ``notes`` joined by ``"; "``."""
        out: dict[str, float | str] = asdict(self)
        out["notes"] = "; ".join(self.notes)
        return out


# --------------------------------------------------------------------------------------------
# input checking
# --------------------------------------------------------------------------------------------


def _stepinfo(
    t: np.ndarray,
    y: np.ndarray,
    r: float,
    y0: float,
    band: float,
    rise_limits: tuple[float, float],
    peak_interpolation: str,
    notes: list[str],
) -> dict[str, float]:
    step = r - y0
    if step == 0.0:
        reason = "undefined for a zero step (r == y0)"
        for name in ("peak_time", "settling_time", "overshoot_pct", "undershoot_pct", "rise_time"):
            notes.append(f"{name}: {reason}")
        return {
            "peak_time": _NAN,
            "settling_time": _NAN,
            "overshoot_pct": _NAN,
            "undershoot_pct": _NAN,
            "rise_time": _NAN,
            "peak_value": _NAN,
        }
    size = abs(step)
    sgn = math.copysign(1.0, step)
    z = sgn * (y - y0) / size  # 0 at y0, 1 at r, whatever the direction
    e = z - 1.0  # signed error in units of the step (positive = past the target)
    out: dict[str, float] = {}

    # settling time
    ts, reason = _band_exit_time(t, e, band)
    out["settling_time"] = ts
    if reason is not None:
        notes.append(f"settling_time: {reason}")

    # overshoot and peak
    k = int(np.argmax(z))
    if peak_interpolation == "parabolic":
        tp, zp = _parabolic_peak(t, z, k)
    else:
        tp, zp = float(t[k]), float(z[k])
    os_frac = max(0.0, zp - 1.0)
    out["overshoot_pct"] = 100.0 * os_frac
    out["undershoot_pct"] = 100.0 * max(0.0, -float(np.min(z)))
    if os_frac > 0.0:
        out["peak_time"] = tp
        out["peak_value"] = y0 + sgn * size * zp
    else:
        entry = _band_entry_time(t, e, band)
        out["peak_time"] = entry
        out["peak_value"] = float(y[k])
        if math.isfinite(entry):
            notes.append(
                f"peak_time: no overshoot; this is the time the response first enters the "
                f"{100 * band:g} % band"
            )
        else:
            notes.append(
                f"peak_time: no overshoot and the response never enters the {100 * band:g} % band"
            )

    # rise time
    lo, hi = rise_limits
    t_lo = _first_crossing_up(t, z, lo)
    t_hi = _first_crossing_up(t, z, hi)
    out["rise_time"] = t_hi - t_lo
    if not math.isfinite(t_hi):
        notes.append(f"rise_time: the response never reaches {100 * hi:g} % of the step")
    return out


def _python_control(
    t: np.ndarray,
    y: np.ndarray,
    r: float,
    band: float,
    rise_limits: tuple[float, float],
    notes: list[str],
) -> dict[str, float]:
    if r == 0.0:
        reason = (
            "undefined in python-control mode for a zero target (thresholds are fractions "
            "of r measured from zero; control.step_info silently uses the last sample instead)"
        )
        for name in ("peak_time", "settling_time", "overshoot_pct", "undershoot_pct", "rise_time"):
            notes.append(f"{name}: {reason}")
        return {
            "peak_time": _NAN,
            "settling_time": _NAN,
            "overshoot_pct": _NAN,
            "undershoot_pct": _NAN,
            "rise_time": _NAN,
            "peak_value": _NAN,
        }
    sgn = math.copysign(1.0, r)
    out: dict[str, float] = {}
    lo_idx = np.flatnonzero(sgn * (y - rise_limits[0] * r) >= 0.0)
    hi_idx = np.flatnonzero(sgn * (y - rise_limits[1] * r) >= 0.0)
    if lo_idx.size and hi_idx.size:
        out["rise_time"] = float(t[hi_idx[0]] - t[lo_idx[0]])
    else:
        out["rise_time"] = _NAN
        notes.append("rise_time: the response never reaches the rise-time thresholds")
    outside = np.flatnonzero(np.abs(y / r - 1.0) >= band)
    settled = 0 if outside.size == 0 else int(outside[-1]) + 1
    if settled < t.size:
        out["settling_time"] = float(t[settled])
    else:
        out["settling_time"] = _NAN
        notes.append("settling_time: never settles (the last sample is outside the band)")
    dy_os = abs(float(np.max(sgn * y))) - abs(r)
    out["overshoot_pct"] = abs(100.0 * dy_os / r) if dy_os > 0.0 else 0.0
    y_us = float(y[int(np.argmin(sgn * y))])
    out["undershoot_pct"] = -100.0 * y_us / r if sgn * y_us < 0.0 else 0.0
    k = int(np.argmax(np.abs(y)))
    out["peak_time"] = float(t[k])
    out["peak_value"] = float(y[k])
    return out


# --------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------


def step_metrics(
    t: ArrayLike,
    y: ArrayLike,
    r: float,
    *,
    y0: float | None = None,
    u: ArrayLike | None = None,
    u_max: float = U_MAX,
    mode: Literal["stepinfo", "python-control"] = "stepinfo",
    band: float = 0.02,
    rise_limits: tuple[float, float] = (0.1, 0.9),
    ss_window: float = 0.5,
    peak_interpolation: Literal["parabolic", "sample"] = "parabolic",
    sat_rtol: float = 1e-9,
) -> StepMetrics:
    """Step-response metrics of the sampled signal ``y(t)`` for a step to the target ``r``.

    Definitions (``mode="stepinfo"``; ``s = sgn(r - y0)``, ``d = |r - y0|``):

    - ``e_ss = |r - mean(y[t >= t_end - ss_window])|`` (sample mean);
    - ``overshoot_pct = 100 * max(0, max s (y - r)) / d``;
    - ``peak_time``: time of the maximum of ``s * y`` (first maximum; refined by the vertex
      of the parabola through the three samples around it with
      ``peak_interpolation="parabolic"``). When the overshoot is 0 it is the first time
      ``|y - r| <= band * d`` (interpolated), and ``notes`` says so;
    - ``settling_time``: the last time ``|y - r|`` leaves ``band * d``, linearly interpolated
      between the last sample outside and the next one; NaN with a note when the last sample
      is outside the band;
    - ``rise_time = t_90 - t_10``, the first times ``s (y - y0) / d`` reaches
      ``rise_limits[1]`` and ``rise_limits[0]`` (interpolated);
    - ``iae = int |r - y| dt``, ``ise = int (r - y)^2 dt`` (trapezoidal rule);
    - ``max_abs_u = max |u|``; ``saturated_frac`` = time with ``|u| >= u_max`` divided by the
      record's duration, each sample holding over the following interval.

    With ``mode="python-control"`` the rise, settling, overshoot and peak figures follow
    ``control.step_info(y, t, final_output=r)`` instead (see the module docstring); ``e_ss``,
    IAE, ISE and the actuator figures are the same in both modes.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times (s), strictly increasing, N >= 2.
    y : array_like, shape (N,)
        The response (any unit, e.g. rad).
    r : float
        The target (same unit as ``y``).
    y0 : float, optional
        The initial value (same unit as ``y``); default ``y[0]``. Ignored in python-control
        mode.
    u : array_like, shape (N,), optional
        The actuator command (V) for ``max_abs_u`` and ``saturated_frac``.
    u_max : float
        Saturation limit of ``u`` (V), default 5 V.
    mode : {"stepinfo", "python-control"}
        The convention (see above).
    band : float
        Settling band as a fraction of the step (default 0.02).
    rise_limits : (float, float)
        Rise-time limits as fractions of the step (default 10 % and 90 %).
    ss_window : float
        Length (s) of the final window averaged for ``e_ss`` (default 0.5 s).
    peak_interpolation : {"parabolic", "sample"}
        Refinement of the peak in stepinfo mode (default parabolic).
    sat_rtol : float
        Relative tolerance of the saturation test ``|u| >= u_max (1 - sat_rtol)``.

    Returns
    -------
    StepMetrics
        Values in the signal's units, and notes for every NaN or fallback value.

    Raises
    ------
    ValueError
        Mismatched lengths, fewer than 2 samples, non-increasing time, NaN or infinite
        samples, non-finite ``r``/``y0``, or an unknown option.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if peak_interpolation not in ("parabolic", "sample"):
        raise ValueError(
            f"peak_interpolation must be 'parabolic' or 'sample', got {peak_interpolation!r}"
        )
    t_arr, y_arr, u_arr = _check_signals(t, y, u)
    r_val = _check_scalar("r", r)
    y0_val = float(y_arr[0]) if y0 is None else _check_scalar("y0", y0)
    band = _check_scalar("band", band)
    if not 0.0 < band < 1.0:
        raise ValueError(f"band must be in (0, 1), got {band}")
    lo, hi = (_check_scalar("rise_limits[0]", rise_limits[0]),
              _check_scalar("rise_limits[1]", rise_limits[1]))  # fmt: skip
    if not 0.0 <= lo < hi <= 1.0:
        raise ValueError(f"rise_limits must satisfy 0 <= low < high <= 1, got {rise_limits}")
    ss_window = _check_scalar("ss_window", ss_window)
    if ss_window <= 0.0:
        raise ValueError(f"ss_window must be positive (s), got {ss_window}")
    u_max = _check_scalar("u_max", u_max)
    if u_max <= 0.0:
        raise ValueError(f"u_max must be positive (V), got {u_max}")

    notes: list[str] = []
    if mode == "stepinfo":
        shape = _stepinfo(t_arr, y_arr, r_val, y0_val, band, (lo, hi), peak_interpolation, notes)
    else:
        shape = _python_control(t_arr, y_arr, r_val, band, (lo, hi), notes)
    e = r_val - y_arr
    e_ss = abs(r_val - _steady_state_mean(t_arr, y_arr, ss_window, notes))
    max_abs_u, sat_frac = _actuator(t_arr, u_arr, u_max, sat_rtol, notes)
    return StepMetrics(
        e_ss=e_ss,
        peak_time=shape["peak_time"],
        settling_time=shape["settling_time"],
        overshoot_pct=shape["overshoot_pct"],
        undershoot_pct=shape["undershoot_pct"],
        rise_time=shape["rise_time"],
        peak_value=shape["peak_value"],
        iae=_trapezoid(np.abs(e), t_arr),
        ise=_trapezoid(e * e, t_arr),
        max_abs_u=max_abs_u,
        saturated_frac=sat_frac,
        y0=y0_val,
        r=r_val,
        mode=mode,
        notes=tuple(notes),
    )


def step_metrics_deg(
    t: ArrayLike,
    y_rad: ArrayLike,
    r_rad: float,
    *,
    y0_rad: float | None = None,
    u: ArrayLike | None = None,
    **options: object,
) -> StepMetrics:
    """:func:`step_metrics` of an angle given in radians, reported in degrees.

    ``e_ss``, ``peak_value``, ``y0`` and ``r`` are in deg, ``iae`` in deg s, ``ise`` in
    deg^2 s; times in s, percentages and the actuator figures (V) are unit-free of the angle.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times (s).
    y_rad : array_like, shape (N,)
        Joint angle (rad).
    r_rad : float
        Target angle (rad).
    y0_rad : float, optional
        Initial angle (rad); default ``y_rad[0]``.
    u : array_like, shape (N,), optional
        Drive command (V).
    **options
        Any keyword option of :func:`step_metrics` (``mode``, ``u_max``, ``band`` ...).
    """
    y_deg = np.degrees(_as_1d("y_rad", y_rad))
    y0_deg = None if y0_rad is None else math.degrees(_check_scalar("y0_rad", y0_rad))
    return step_metrics(
        t, y_deg, math.degrees(_check_scalar("r_rad", r_rad)), y0=y0_deg, u=u, **options
    )  # type: ignore[arg-type]
