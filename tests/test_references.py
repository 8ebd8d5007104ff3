"""Reference blocks against their closed forms, and the tasks that use them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nnpid_cosim.blocks.references import (
    QuinticMove,
    QuinticReference,
    SineReference,
    SineWave,
    quintic_profile,
)


def test_quintic_profile_boundary_conditions_and_symmetry():
    assert quintic_profile(0.0) == (0.0, 0.0, 0.0)
    s1, ds1, dds1 = quintic_profile(1.0)
    assert (s1, ds1, dds1) == (1.0, 0.0, 0.0)
    s, ds, dds = quintic_profile(0.5)
    assert s == pytest.approx(0.5)
    assert ds == pytest.approx(1.875)  # peak velocity of the rest-to-rest quintic: 15/8
    assert dds == pytest.approx(0.0)
    for tau in np.linspace(0, 1, 11):
        assert quintic_profile(tau)[0] + quintic_profile(1 - tau)[0] == pytest.approx(1.0)
    assert quintic_profile(-3.0)[0] == 0.0 and quintic_profile(7.0)[0] == 1.0


def test_quintic_profile_derivatives_match_finite_differences():
    h = 1e-6
    for tau in (0.1, 0.3, 0.62, 0.9):
        s_p, ds_p, _ = quintic_profile(tau + h)
        s_m, ds_m, _ = quintic_profile(tau - h)
        _, ds, dds = quintic_profile(tau)
        assert (s_p - s_m) / (2 * h) == pytest.approx(ds, rel=1e-7)
        assert (ds_p - ds_m) / (2 * h) == pytest.approx(dds, rel=1e-6, abs=1e-8)


def test_quintic_reference_against_closed_form():
    q0, q1 = np.array([0.0, -1.0]), np.array([1.0, 0.5])
    block = QuinticReference(q0, q1, start=0.5, duration=2.0)
    for t in (0.0, 0.5, 1.0, 1.5, 2.2, 2.5, 4.0):
        tau = min(max((t - 0.5) / 2.0, 0.0), 1.0)
        expected = q0 + (q1 - q0) * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
        np.testing.assert_allclose(block.outputs(t, None)["y"], expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(block.outputs(2.5, None)["y"], q1)


def test_sine_reference_against_closed_form():
    block = SineReference([0.2, -0.4], 0.1, 0.5, start=1.0)
    np.testing.assert_array_equal(block.outputs(0.3, None)["y"], [0.2, -0.4])
    for t in (1.0, 1.25, 1.5, 2.0, 3.7):
        expected = np.array([0.2, -0.4]) + 0.1 * math.sin(2 * math.pi * 0.5 * (t - 1.0))
        np.testing.assert_allclose(block.outputs(t, None)["y"], expected, rtol=0, atol=1e-15)
    assert block.outputs(1.5, None)["y"][0] == pytest.approx(0.3)  # a quarter period: +A


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: QuinticReference(0.0, 1.0, duration=0.0), "duration"),
        (lambda: QuinticReference([0.0, 1.0], [1.0, 2.0, 3.0]), "different lengths"),
        (lambda: SineReference(0.0, 1.0, frequency=-1.0), "frequency"),
        (lambda: SineReference(0.0, float("nan"), frequency=1.0), "amplitude"),
        (lambda: QuinticMove(duration=float("inf")), "duration"),
        (lambda: SineWave(amplitude_deg=0.0), "amplitude_deg"),
        (lambda: SineWave(frequency="fast"), "frequency"),
    ],
)
def test_bad_parameters_are_named(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_scenario_specs_build_their_blocks():
    q0, q_ref = (0.0, -1.0, 0.0, 0.0), (0.5, -0.5, 1.0, 0.5)
    move = QuinticMove(duration=1.0).block(q0, q_ref)
    np.testing.assert_array_equal(move.outputs(0.0, None)["y"], q0)
    np.testing.assert_array_equal(move.outputs(1.0, None)["y"], q_ref)
    sine = SineWave(10.0, 0.5).block(q0, q_ref)
    np.testing.assert_allclose(
        sine.outputs(0.5, None)["y"], np.array(q_ref) + math.radians(10.0), atol=1e-15
    )
