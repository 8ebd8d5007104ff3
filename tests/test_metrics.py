"""Tests of nnpid_cosim.analysis.metrics against independent closed forms and references."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import brentq

from nnpid_cosim.analysis.metrics import StepMetrics, step_metrics, step_metrics_deg
from nnpid_cosim.analysis.registry import METRICS_CSV_COLUMNS, csv_row, trace_metrics_deg

WN = 10.0  # rad/s, natural frequency of the second-order test system


# --------------------------------------------------------------------------------------------
# the closed-form second-order step  y = 1 - e^{-s t} (cos wd t + s/wd sin wd t)
# --------------------------------------------------------------------------------------------


def _second_order(zeta: float, t: np.ndarray | float) -> np.ndarray | float:
    sigma = zeta * WN
    wd = WN * math.sqrt(1.0 - zeta**2)
    return 1.0 - np.exp(-sigma * t) * (np.cos(wd * t) + sigma / wd * np.sin(wd * t))


def _second_order_reference(zeta: float) -> dict[str, float]:
    """Peak time, overshoot, rise and settling time from the analytic response."""
    sigma = zeta * WN
    wd = WN * math.sqrt(1.0 - zeta**2)
    tp = math.pi / wd
    out = {
        "peak_time": tp,
        "overshoot_pct": 100.0 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)),
    }
    # y rises monotonically on [0, pi/wd]
    t10 = brentq(lambda s: _second_order(zeta, s) - 0.1, 0.0, tp, xtol=1e-14)
    t90 = brentq(lambda s: _second_order(zeta, s) - 0.9, 0.0, tp, xtol=1e-14)
    out["rise_time"] = t90 - t10
    # the error's extrema are at n pi / wd with |e| = exp(-sigma n pi / wd): the last one above
    # the band is n*, and |e| = 0.02 has exactly one root between t_n* and t_(n*+1)
    n_star = math.floor(math.log(50.0) * wd / (sigma * math.pi))
    lo, hi = n_star * math.pi / wd, (n_star + 1) * math.pi / wd
    out["settling_time"] = brentq(
        lambda s: abs(1.0 - _second_order(zeta, s)) - 0.02, lo, hi, xtol=1e-14
    )
    out["ise"] = (1.0 + 4.0 * zeta**2) / (4.0 * zeta * WN)
    return out


@pytest.mark.parametrize("zeta", [0.1, 0.3, 0.5, 0.7, 0.9])
def test_second_order_closed_form(zeta: float) -> None:
    t_end = 12.0 / (zeta * WN) + 1.0
    t = np.linspace(0.0, t_end, int(round(t_end / 1e-4)) + 1)
    y = _second_order(zeta, t)
    m = step_metrics(t, y, r=1.0)
    ref = _second_order_reference(zeta)
    for name in ("peak_time", "overshoot_pct", "rise_time", "settling_time", "ise"):
        assert getattr(m, name) == pytest.approx(ref[name], abs=1e-6), name
    assert m.e_ss < 1e-6
    assert m.undershoot_pct == 0.0
    assert m.notes == ("max_abs_u: no u given", "saturated_frac: no u given")


@pytest.mark.parametrize("zeta", [1.0, 2.0])
def test_overdamped_iae_and_no_overshoot_rule(zeta: float) -> None:
    # e = 1 - y >= 0 for zeta >= 1, so IAE = int e dt = 2 zeta / wn (final value theorem)
    t = np.linspace(0.0, 10.0, 100001)
    if zeta == 1.0:
        y = 1.0 - np.exp(-WN * t) * (1.0 + WN * t)
    else:
        p1, p2 = WN * (zeta - math.sqrt(zeta**2 - 1)), WN * (zeta + math.sqrt(zeta**2 - 1))
        y = 1.0 - (p2 * np.exp(-p1 * t) - p1 * np.exp(-p2 * t)) / (p2 - p1)
    m = step_metrics(t, y, r=1.0)
    assert m.iae == pytest.approx(2.0 * zeta / WN, abs=1e-6)
    assert m.overshoot_pct == 0.0
    # %OS = 0: the peak time is the first entry into the 2 % band (= the settling time here)
    assert m.peak_time == pytest.approx(m.settling_time, abs=1e-12)
    assert "first enters the 2 % band" in m.note_for("peak_time")


def test_first_order_closed_form() -> None:
    t = np.linspace(0.0, 10.0, 100001)
    m = step_metrics(t, 1.0 - np.exp(-t), r=1.0)
    assert m.rise_time == pytest.approx(math.log(9.0), abs=1e-6)
    assert m.settling_time == pytest.approx(math.log(50.0), abs=1e-6)
    assert m.iae == pytest.approx(1.0 - math.exp(-10.0), abs=1e-6)
    assert m.ise == pytest.approx(0.5 * (1.0 - math.exp(-20.0)), abs=1e-6)


# --------------------------------------------------------------------------------------------
# MATLAB's documented stepinfo example: tf([1 5 5], [1 1.65 5 6.5 2])
# --------------------------------------------------------------------------------------------

MATLAB_SYS = ct.tf([1, 5, 5], [1, 1.65, 5, 6.5, 2])
MATLAB_INFO = {"rise_time": 3.8456, "settling_time": 27.9762, "overshoot_pct": 7.4915,
               "peak_time": 8.0530}  # fmt: skip


def test_matlab_example_on_matlabs_grid() -> None:
    # MATLAB evaluates the response on its own coarse grid: its PeakTime 8.0530 s is a sample
    # (the continuous peak is at 8.0839 s). On the uniform grid with 8.0530 s as its 92nd
    # sample our interpolated crossings and the sample peak give MATLAB's four figures.
    dt = 8.053 / 92
    t = np.arange(0.0, 80.0, dt)
    y = ct.step_response(MATLAB_SYS, t).outputs
    m = step_metrics(t, y, r=2.5, y0=0.0, peak_interpolation="sample")
    for name, value in MATLAB_INFO.items():
        assert round(getattr(m, name), 4) == pytest.approx(value, abs=1e-9), name


def test_matlab_example_on_a_fine_grid() -> None:
    # on a fine grid the figures converge to the continuous response's; they differ from
    # MATLAB's by less than MATLAB's grid spacing (times) and 0.5 % (overshoot), the tolerance
    # python-control's own tests use for this example
    t = np.arange(0.0, 60.0, 1e-3)
    y = ct.step_response(MATLAB_SYS, t).outputs
    m = step_metrics(t, y, r=2.5, y0=0.0)
    matlab_dt = 8.053 / 92
    for name in ("rise_time", "settling_time", "peak_time"):
        assert getattr(m, name) == pytest.approx(MATLAB_INFO[name], abs=matlab_dt), name
    assert m.overshoot_pct == pytest.approx(MATLAB_INFO["overshoot_pct"], rel=5e-3)
    # and the continuous figures, independently: the step response's extremum (y' = impulse
    # response = 0) and the crossings, by root finding on the exact (matrix-exponential) response
    sys_ss = ct.ss(MATLAB_SYS)
    a, b, c, d = (np.asarray(m) for m in (sys_ss.A, sys_ss.B, sys_ss.C, sys_ss.D))
    a_inv_b = np.linalg.solve(a, b)

    def y_of(s: float) -> float:  # C A^-1 (e^{As} - I) B + D
        return float((c @ (expm(a * s) @ a_inv_b - a_inv_b) + d)[0, 0])

    def dy_of(s: float) -> float:  # the impulse response C e^{As} B
        return float((c @ expm(a * s) @ b)[0, 0])

    # the response has a fast oscillatory mode: bracket each root by the samples around it
    kp = int(np.argmax(y))
    tp = brentq(dy_of, t[kp - 1], t[kp + 1], xtol=1e-12)
    assert m.peak_time == pytest.approx(tp, abs=1e-6)
    assert m.overshoot_pct == pytest.approx(100.0 * (y_of(tp) - 2.5) / 2.5, abs=1e-6)
    k10, k90 = int(np.flatnonzero(y >= 0.25)[0]), int(np.flatnonzero(y >= 2.25)[0])
    t10 = brentq(lambda s: y_of(s) - 0.25, t[k10 - 1], t[k10], xtol=1e-12)
    t90 = brentq(lambda s: y_of(s) - 2.25, t[k90 - 1], t[k90], xtol=1e-12)
    assert m.rise_time == pytest.approx(t90 - t10, abs=1e-6)
    k = int(np.flatnonzero(np.abs(y - 2.5) > 0.05)[-1])
    ts = brentq(lambda s: abs(y_of(s) - 2.5) - 0.05, t[k], t[k + 1], xtol=1e-12)
    assert m.settling_time == pytest.approx(ts, abs=1e-6)


# --------------------------------------------------------------------------------------------
# python-control compatible mode
# --------------------------------------------------------------------------------------------


def _compat_cases() -> list[tuple[str, np.ndarray, np.ndarray, float]]:
    t = np.linspace(0.0, 60.0, 3001)
    y_matlab = ct.step_response(MATLAB_SYS, t).outputs
    t2 = np.linspace(0.0, 3.0, 1501)
    cases = [("matlab", t, y_matlab, 2.5)]
    for zeta in (0.2, 0.6):
        cases.append((f"2nd-order zeta {zeta}", t2, 3.0 * _second_order(zeta, t2), 3.0))
        cases.append((f"2nd-order zeta {zeta} downwards", t2, -2.0 * _second_order(zeta, t2), -2.0))
    # non-minimum phase, python-control's own docstring example (undershoot)
    t3 = np.linspace(0.0, 20.0, 2001)
    cases.append(("nmp", t3, ct.step_response(ct.tf([-1, 1], [1, 1, 1]), t3).outputs, 1.0))
    # never settles: python-control reports NaN as well
    cases.append(("oscillator", t2, 1.0 - np.cos(8.0 * t2), 1.0))
    return cases


@pytest.mark.parametrize("case", _compat_cases(), ids=lambda c: c[0])
def test_python_control_mode_equals_step_info(case) -> None:
    _, t, y, r = case
    ref = ct.step_info(y, t, final_output=r)
    m = step_metrics(t, y, r, mode="python-control")
    pairs = {
        "RiseTime": m.rise_time,
        "SettlingTime": m.settling_time,
        "Overshoot": m.overshoot_pct,
        "Undershoot": m.undershoot_pct,
        "PeakTime": m.peak_time,
        "Peak": abs(m.peak_value),
    }
    for key, ours in pairs.items():
        np.testing.assert_allclose(ours, ref[key], rtol=1e-12, atol=0.0, err_msg=key)


def test_python_control_mode_ignores_y0_and_zero_target() -> None:
    t = np.linspace(0.0, 3.0, 1501)
    y = 1.0 + 2.0 * _second_order(0.5, t)  # from 1 to 3
    ref = ct.step_info(y, t, final_output=3.0)
    compat = step_metrics(t, y, 3.0, mode="python-control")
    ours = step_metrics(t, y, 3.0)
    assert compat.rise_time == ref["RiseTime"]
    assert compat.overshoot_pct == pytest.approx(ref["Overshoot"], rel=1e-12)
    # python-control measures from zero: 10 % of 3 is below y0 = 1, so its rise starts at t=0
    assert ref["RiseTime"] == t[np.flatnonzero(y >= 2.7)[0]]
    # relative to y0 the overshoot is the unit response's (python-control's is 2/3 of it)
    os_unit = step_metrics(t, _second_order(0.5, t), 1.0).overshoot_pct
    assert ours.overshoot_pct == pytest.approx(os_unit, rel=1e-9)
    assert compat.overshoot_pct == pytest.approx(os_unit * 2.0 / 3.0, rel=1e-3)
    # zero target: control.step_info silently uses the last sample; we refuse with a reason
    y_down = 1.0 - _second_order(0.5, t)
    assert ct.step_info(y_down, t, final_output=0.0) == ct.step_info(y_down, t)
    z = step_metrics(t, y_down, 0.0, mode="python-control")
    assert math.isnan(z.settling_time) and math.isnan(z.rise_time)
    assert "zero target" in z.note_for("settling_time")


# --------------------------------------------------------------------------------------------
# offsets, directions, zero targets, never settling
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("y0", "r"), [(1.0, 4.0), (4.0, 1.0), (-1.5, 0.0), (0.7, -0.3)])
def test_offset_and_direction_invariance(y0: float, r: float) -> None:
    t = np.linspace(0.0, 3.0, 30001)
    unit = step_metrics(t, _second_order(0.4, t), 1.0)
    m = step_metrics(t, y0 + (r - y0) * _second_order(0.4, t), r)
    scale = abs(r - y0)
    assert m.y0 == y0 and m.r == r
    for name in ("peak_time", "settling_time", "rise_time", "overshoot_pct"):
        assert getattr(m, name) == pytest.approx(getattr(unit, name), abs=1e-9), name
    assert m.iae == pytest.approx(scale * unit.iae, rel=1e-9)
    assert m.ise == pytest.approx(scale**2 * unit.ise, rel=1e-9)
    assert m.peak_value == pytest.approx(y0 + (r - y0) * (1 + unit.overshoot_pct / 100), abs=1e-9)


def test_never_settles() -> None:
    t = np.linspace(0.0, 5.0, 5001)
    m = step_metrics(t, 1.0 - 0.5 * np.cos(6.0 * t), r=1.0, y0=0.0)
    assert math.isnan(m.settling_time)
    assert not m.settled
    assert "never settles" in m.note_for("settling_time")
    # a slow response that has not reached 90 % by the end
    slow = step_metrics(t, 1.0 - np.exp(-0.2 * t), r=1.0)
    assert math.isnan(slow.settling_time) and math.isnan(slow.rise_time)
    assert "never reaches 90 %" in slow.note_for("rise_time")
    assert "never enters" in slow.note_for("peak_time")


def test_zero_step_gives_nan_with_reason() -> None:
    t = np.linspace(0.0, 1.0, 101)
    m = step_metrics(t, np.full(101, 2.0), r=2.0)
    assert math.isnan(m.overshoot_pct) and math.isnan(m.settling_time)
    assert "zero step" in m.note_for("overshoot_pct")
    assert m.e_ss == 0.0 and m.iae == 0.0


def test_steady_state_error_window() -> None:
    t = np.linspace(0.0, 5.0, 5001)
    y = np.where(t < 4.5, 0.0, 0.98)  # the last 0.5 s (501 samples) sit at 0.98
    assert step_metrics(t, y, r=1.0).e_ss == pytest.approx(0.02, abs=1e-15)
    y2 = np.where(t < 4.5, 1.0, 1.0 + np.linspace(-0.01, 0.03, 5001))
    assert step_metrics(t, y2, r=1.0).e_ss == pytest.approx(
        abs(np.mean(y2[4500:]) - 1.0), abs=1e-15
    )
    short = step_metrics(t[:101], y[:101], r=1.0)
    assert "shorter than" in short.note_for("e_ss")


def test_actuator_figures() -> None:
    t = np.linspace(0.0, 1.0, 1001)  # 1 ms steps
    u = np.where(t < 0.3 - 1e-12, -5.0, 2.0)
    u[500] = 7.0
    m = step_metrics(t, t, r=1.0, y0=0.0, u=u)
    assert m.max_abs_u == 7.0
    # samples 0..299 at -5 V and sample 500 at 7 V, each held for 1 ms
    assert m.saturated_frac == pytest.approx(0.301, abs=1e-12)


def test_degrees_helper_and_csv_row() -> None:
    t = np.linspace(0.0, 3.0, 3001)
    q0, qr = math.radians(-90.0), math.radians(-30.0)
    q = q0 + (qr - q0) * _second_order(0.5, t)
    m = step_metrics_deg(t, q, qr, u=np.full(t.size, 1.0))
    direct = step_metrics(t, np.degrees(q), -30.0, u=np.full(t.size, 1.0))
    assert m.r == pytest.approx(-30.0) and m.y0 == pytest.approx(-90.0)
    assert m.iae == pytest.approx(direct.iae, rel=1e-12)
    row = csv_row(m)
    assert tuple(row) == METRICS_CSV_COLUMNS
    assert row["iae_deg_s"] == m.iae and row["max_abs_u_V"] == 1.0
    assert row["saturated_frac"] == 0.0
    assert isinstance(m, StepMetrics) and m.as_dict()["notes"] == ""


def test_trace_metrics_per_joint() -> None:
    t = np.linspace(0.0, 3.0, 3001)
    q0 = np.radians([0.0, -90.0, 0.0, 0.0])
    qr = np.radians([45.0, -30.0, 60.0, 30.0])
    shape = _second_order(0.5, t)[:, None]
    q = q0 + (qr - q0) * shape
    r = np.broadcast_to(qr, q.shape)
    ms = trace_metrics_deg(t, r, q, u=np.zeros_like(q))
    assert len(ms) == 4
    unit = step_metrics(t, shape[:, 0], 1.0)
    for j, m in enumerate(ms):
        assert m.overshoot_pct == pytest.approx(unit.overshoot_pct, abs=1e-9)
        assert m.r == pytest.approx(math.degrees(qr[j]))
    with pytest.raises(ValueError, match="shape"):
        trace_metrics_deg(t, r[:, :3], q)


@pytest.mark.parametrize(
    ("t", "y", "match"),
    [
        ([0.0, 1.0, 2.0], [0.0, 1.0], "same length"),
        ([0.0], [0.0], "at least 2 samples"),
        ([0.0, 2.0, 1.0], [0.0, 1.0, 1.0], "strictly increasing"),
        ([0.0, 1.0, 1.0], [0.0, 1.0, 1.0], "strictly increasing"),
        ([0.0, 1.0, 2.0], [0.0, float("nan"), 1.0], "NaN"),
        ([0.0, float("nan"), 2.0], [0.0, 1.0, 1.0], "NaN"),
        ([[0.0, 1.0]], [[0.0, 1.0]], "one-dimensional"),
    ],
)
def test_bad_input(t, y, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        step_metrics(t, y, r=1.0)


def test_bad_options() -> None:
    t, y = [0.0, 1.0, 2.0], [0.0, 1.0, 1.0]
    with pytest.raises(ValueError, match="mode"):
        step_metrics(t, y, 1.0, mode="matlab")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="r must be finite"):
        step_metrics(t, y, float("nan"))
    with pytest.raises(ValueError, match="u must have the same length|same length"):
        step_metrics(t, y, 1.0, u=[1.0])
    with pytest.raises(ValueError, match="band"):
        step_metrics(t, y, 1.0, band=0.0)
    with pytest.raises(TypeError):
        step_metrics(t, y, 1.0, bogus=1)  # type: ignore[call-arg]
