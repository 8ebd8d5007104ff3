"""The sample-level pieces of the step-response metrics: input checks, interpolated
threshold crossings, the parabolic peak, the 2 % band's exit and entry, the trapezoidal
integral, the steady-state mean and the actuator summary.

Private helpers of :mod:`nnpid_cosim.analysis.metrics` (the conventions ``stepinfo`` and
``python-control`` are built from them there); every time is in the signal's time unit
(s), every value in the signal's own unit.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

__all__: list[str] = []

_NAN = float("nan")


def _as_1d(name: str, value: ArrayLike) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    return arr


def _check_scalar(name: str, value: float) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real number, got {value!r}") from exc
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {out}")
    return out


def _check_signals(
    t: ArrayLike, y: ArrayLike, u: ArrayLike | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    t_arr = _as_1d("t", t)
    y_arr = _as_1d("y", y)
    if t_arr.size < 2:
        raise ValueError(f"need at least 2 samples, got {t_arr.size}")
    if y_arr.size != t_arr.size:
        raise ValueError(f"t and y must have the same length, got {t_arr.size} and {y_arr.size}")
    if not np.all(np.isfinite(t_arr)):
        raise ValueError("t contains NaN or infinite values")
    if not np.all(np.isfinite(y_arr)):
        bad = int(np.flatnonzero(~np.isfinite(y_arr))[0])
        raise ValueError(f"y contains NaN or infinite values (first at index {bad})")
    dt = np.diff(t_arr)
    if np.any(dt <= 0.0):
        bad = int(np.flatnonzero(dt <= 0.0)[0])
        raise ValueError(
            f"t must be strictly increasing; t[{bad + 1}] = {t_arr[bad + 1]} "
            f"<= t[{bad}] = {t_arr[bad]}"
        )
    u_arr = None
    if u is not None:
        u_arr = _as_1d("u", u)
        if u_arr.size != t_arr.size:
            raise ValueError(
                f"t and u must have the same length, got {t_arr.size} and {u_arr.size}"
            )
        if not np.all(np.isfinite(u_arr)):
            raise ValueError("u contains NaN or infinite values")
    return t_arr, y_arr, u_arr


# --------------------------------------------------------------------------------------------
# small numerical helpers
# --------------------------------------------------------------------------------------------


def _first_crossing_up(t: np.ndarray, z: np.ndarray, level: float) -> float:
    """First time ``z`` reaches ``level`` from below, linearly interpolated; NaN if never."""
    idx = np.flatnonzero(z >= level)
    if idx.size == 0:
        return _NAN
    k = int(idx[0])
    if k == 0:
        return float(t[0])
    z0, z1 = z[k - 1], z[k]
    return float(t[k - 1] + (level - z0) / (z1 - z0) * (t[k] - t[k - 1]))


def _parabolic_peak(t: np.ndarray, z: np.ndarray, k: int) -> tuple[float, float]:
    """Vertex of the parabola through samples ``k-1, k, k+1`` (time, value).

    Falls back to the sample itself at the ends of the record or when the three samples are
    not strictly concave. The vertex is kept inside ``[t[k-1], t[k+1]]``.
    """
    if k <= 0 or k >= z.size - 1:
        return float(t[k]), float(z[k])
    ta, tc = t[k - 1] - t[k], t[k + 1] - t[k]
    za, zb, zc = z[k - 1], z[k], z[k + 1]
    # z(s) = a s^2 + b s + zb with s = time - t[k]
    denom = ta * tc * (ta - tc)
    a = (tc * (za - zb) - ta * (zc - zb)) / denom
    b = (ta * ta * (zc - zb) - tc * tc * (za - zb)) / denom
    if not a < 0.0:
        return float(t[k]), float(z[k])
    s = min(max(-b / (2.0 * a), ta), tc)
    return float(t[k] + s), float(a * s * s + b * s + zb)


def _trapezoid(f: np.ndarray, t: np.ndarray) -> float:
    """Trapezoidal integral of samples ``f`` over times ``t``."""
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))


def _band_exit_time(t: np.ndarray, e: np.ndarray, band: float) -> tuple[float, str | None]:
    """Last time ``|e|`` leaves ``[-band, band]`` (interpolated) and a reason when NaN."""
    outside = np.flatnonzero(np.abs(e) > band)
    if outside.size == 0:
        return float(t[0]), None
    k = int(outside[-1])
    if k == e.size - 1:
        return _NAN, (
            f"never settles: |y - r| = {abs(e[-1]):.4g} is outside the band {band:.4g} "
            f"at the end of the record (t = {t[-1]:.6g} s)"
        )
    ek, ek1 = e[k], e[k + 1]
    edge = math.copysign(band, ek)
    return float(t[k] + (ek - edge) / (ek - ek1) * (t[k + 1] - t[k])), None


def _band_entry_time(t: np.ndarray, e: np.ndarray, band: float) -> float:
    """First time ``|e|`` enters ``[-band, band]`` (interpolated); NaN if never."""
    inside = np.flatnonzero(np.abs(e) <= band)
    if inside.size == 0:
        return _NAN
    k = int(inside[0])
    if k == 0:
        return float(t[0])
    ek1, ek = e[k - 1], e[k]
    edge = math.copysign(band, ek1)
    return float(t[k - 1] + (ek1 - edge) / (ek1 - ek) * (t[k] - t[k - 1]))


def _steady_state_mean(t: np.ndarray, y: np.ndarray, window: float, notes: list[str]) -> float:
    start = t[-1] - window
    tol = 1e-9 * max(1.0, abs(t[-1]))
    sel = t >= start - tol
    if t[0] > start + tol:
        notes.append(
            f"e_ss: the record ({t[-1] - t[0]:.6g} s) is shorter than the {window:g} s "
            "window; the whole record was averaged"
        )
    return float(np.mean(y[sel]))


def _actuator(
    t: np.ndarray, u: np.ndarray | None, u_max: float, sat_rtol: float, notes: list[str]
) -> tuple[float, float]:
    if u is None:
        notes.append("max_abs_u: no u given")
        notes.append("saturated_frac: no u given")
        return _NAN, _NAN
    abs_u = np.abs(u)
    sat = abs_u[:-1] >= u_max * (1.0 - sat_rtol)
    frac = float(np.sum(np.diff(t)[sat]) / (t[-1] - t[0]))
    return float(np.max(abs_u)), frac


# --------------------------------------------------------------------------------------------
# the two conventions
# --------------------------------------------------------------------------------------------
