"""Tests of nnpid_cosim.analysis.tracking against closed-form signals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nnpid_cosim.analysis.tracking import (
    RECOVERY_BAND,
    TRACKING_CSV_COLUMNS,
    max_abs_error,
    peak_deviation,
    recovery_time,
    rms_du,
    rms_error,
    total_variation,
    tracking_row_deg,
)
from nnpid_cosim.constants import STEP

T = np.arange(0.0, 4.0, STEP)  # 4 s at 1 ms: an integer number of 0.5 Hz periods (two)


def test_rms_and_max_error_of_a_sine_about_a_moving_reference() -> None:
    amplitude = math.radians(10.0)  # rad
    r = 0.3 + 0.2 * T  # any reference: only y - r matters
    y = r + amplitude * np.sin(2 * np.pi * 0.5 * T + 0.3)
    # over whole periods the mean square of A sin is A^2 / 2 (exactly, for uniform samples)
    assert rms_error(y, r) == pytest.approx(amplitude / math.sqrt(2.0), rel=1e-12)
    # the sampled maximum is within the phase step of the crest: A cos(pi f h)
    assert max_abs_error(y, r) <= amplitude
    assert max_abs_error(y, r) >= amplitude * math.cos(np.pi * 0.5 * STEP)


def test_errors_of_a_constant_offset_and_a_scalar_reference() -> None:
    y = np.full(100, 2.5)
    assert rms_error(y, 2.0) == pytest.approx(0.5, abs=1e-15)
    assert max_abs_error(y, 3.0) == pytest.approx(0.5, abs=1e-15)
    assert rms_error(y, 2.5) == 0.0


def test_peak_deviation_counts_only_samples_from_the_event_on() -> None:
    t_event = 2.0
    e = np.where(T < t_event, 0.5, 0.0)  # a large error before the event is ignored
    after = T >= t_event
    e[after] = 0.1 * (T[after] - t_event) * np.exp(-(T[after] - t_event) / 0.1)
    # max of a x exp(-x / tau) is a tau / e at x = tau (0.1 s lies on the 1 ms grid)
    assert peak_deviation(T, e, 0.0, t_event) == pytest.approx(0.1 * 0.1 / math.e, rel=1e-9)
    # with the event at 0 the earlier, larger error counts
    assert peak_deviation(T, e, 0.0, 0.0) == 0.5


def test_recovery_time_of_an_exponential_decay() -> None:
    # after the event at t_e the error decays from D with time constant tau; the band is
    # 2 % of a stated amplitude A: |e| = D exp(-t / tau) = 0.02 A at t = tau ln(D / (0.02 A))
    t_e, d, tau, amplitude = 2.5, 0.05, 0.08, math.radians(30.0)
    e = np.where(T >= t_e, d * np.exp(-(T - t_e) / tau), 0.0)
    expected = tau * math.log(d / (RECOVERY_BAND * amplitude))
    got = recovery_time(T, e, 0.0, t_e, amplitude=amplitude)
    # linear interpolation of a convex decay: error below (h^2 / 8) |e''| / |e'| = h^2/(8 tau)
    assert got == pytest.approx(expected, abs=STEP**2 / (8 * tau) + 1e-12)
    # a wider band is entered sooner, by tau ln 2 for twice the width
    wider = recovery_time(T, e, 0.0, t_e, amplitude=amplitude, band=2 * RECOVERY_BAND)
    assert got - wider == pytest.approx(tau * math.log(2.0), abs=1e-5)


def test_recovery_time_edge_cases() -> None:
    small = np.full(T.size, 1e-4)
    assert recovery_time(T, small, 0.0, 1.0, amplitude=1.0) == 0.0  # never leaves the band
    ramp = 0.1 * T  # leaves the band and never returns within the record
    assert math.isnan(recovery_time(T, ramp, 0.0, 1.0, amplitude=1.0))
    # an excursion that re-enters counts from its last exit, not its first entry
    e = np.zeros(T.size)
    e[(T >= 1.0) & (T < 1.2)] = 1.0
    e[(T >= 1.5) & (T < 1.6)] = 1.0
    got = recovery_time(T, e, 0.0, 1.0, amplitude=1.0)
    # last sample outside is t = 1.599; linear to 0 at 1.600 crosses 0.02 at 98 % of the step
    assert got == pytest.approx(0.599 + 0.98 * STEP, abs=1e-9)


def test_total_variation_and_rms_du() -> None:
    u = 2.0 * np.sin(2 * np.pi * 0.5 * T)  # samples include the crests (t = 0.5 s, 1.5 s ...)
    # two periods, each going 0 -> 2 -> -2 -> 0 (4 x amplitude per period), except that the
    # last sample, t = 4 s - h, stops 2 sin(pi h) short of 0
    assert total_variation(u) == pytest.approx(16.0 - 2.0 * math.sin(np.pi * STEP), rel=1e-12)
    ramp = 5.0 - 0.003 * np.arange(1000)  # V: a constant change of -3 mV per sample
    assert total_variation(ramp) == pytest.approx(0.003 * 999, rel=1e-12)
    assert rms_du(ramp) == pytest.approx(0.003, rel=1e-12)
    square = np.tile([1.0, -1.0], 50)  # |du| = 2 V on every one of the 99 changes
    assert rms_du(square) == pytest.approx(2.0, rel=1e-15)
    assert total_variation(square) == pytest.approx(198.0, rel=1e-15)
    assert total_variation([3.0]) == 0.0


def test_tracking_row_converts_angles_to_degrees_only() -> None:
    q_ref = 0.5  # rad
    q = q_ref + math.radians(2.0) * np.sin(2 * np.pi * 0.5 * T)
    u = np.linspace(0.0, 1.0, T.size)
    row = tracking_row_deg(T, q, q_ref, u)
    assert tuple(row) == TRACKING_CSV_COLUMNS
    assert row["rms_error_deg"] == pytest.approx(2.0 / math.sqrt(2.0), rel=1e-12)
    assert row["tv_u_V"] == pytest.approx(1.0, rel=1e-12)  # V, not converted
    assert math.isnan(row["peak_deviation_deg"]) and math.isnan(row["recovery_time_s"])
    hold = tracking_row_deg(T, q, q_ref, u, t_event=1.0, amplitude=math.radians(60.0))
    assert hold["peak_deviation_deg"] == pytest.approx(2.0, rel=1e-6)
    # band 2 % of 60 deg = 1.2 deg: |2 deg sin(pi t)| last leaves it at t = 4 - asin(0.6) / pi
    expected = 4.0 - math.asin(0.6) / np.pi - 1.0
    assert hold["recovery_time_s"] == pytest.approx(expected, abs=1e-5)


def test_bad_input_is_refused_with_a_clear_message() -> None:
    with pytest.raises(ValueError, match="1-D"):
        rms_error(np.zeros((3, 2)), 0.0)
    with pytest.raises(ValueError, match="shape of y"):
        rms_error(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="finite; sample 1"):
        max_abs_error([0.0, math.nan], 0.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        peak_deviation([0.0, 0.0, 1.0], np.zeros(3), 0.0, 0.0)
    with pytest.raises(ValueError, match="one time per sample"):
        peak_deviation([0.0, 1.0], np.zeros(3), 0.0, 0.0)
    with pytest.raises(ValueError, match="no sample at or after"):
        peak_deviation(T, np.zeros(T.size), 0.0, 10.0)
    with pytest.raises(ValueError, match="amplitude must be a positive"):
        recovery_time(T, np.zeros(T.size), 0.0, 1.0, amplitude=0.0)
    with pytest.raises(ValueError, match="at least 2"):
        rms_du([1.0])
    with pytest.raises(ValueError, match="amplitude"):
        tracking_row_deg(T, np.zeros(T.size), 0.0, np.zeros(T.size), t_event=1.0)
