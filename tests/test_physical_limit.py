"""Tests of nnpid_cosim.analysis.physical_limit: the minimum-time bound T_min."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nnpid_cosim.analysis.physical_limit import (
    minimum_time,
    scenario_minimum_times,
    speed_limit_bound,
)
from nnpid_cosim.plants import Q0_HANGING, Q_REF, ArmParameters, ArmPlant

H = 1e-3  # s, the plant's communication step


@pytest.fixture(scope="module")
def solutions():
    return {payload: minimum_time(Q0_HANGING, Q_REF, payload=payload) for payload in (0.0, 2.0)}


@pytest.fixture(params=[0.0, 2.0], ids=["no-load", "max-load"])
def solved(request, solutions):
    return solutions[request.param]


def test_t_min_is_above_the_speed_limit_bound(solved) -> None:
    params = ArmParameters(payload=solved.payload)
    # independent of the module: 60 deg (joints 2 and 3) at 316 rad/s / 100 = 3.16 rad/s
    bound = math.radians(60.0) / (316.0 / 100.0)
    assert speed_limit_bound(Q0_HANGING, Q_REF, params) == pytest.approx(bound, rel=1e-12)
    assert solved.status == "Solve_Succeeded"
    assert solved.t_min > bound
    # and not absurdly far above it: the motors are strong and fast (T_min < 2x the bound)
    assert solved.t_min < 2.0 * bound
    assert np.all(np.abs(solved.u) <= 5.0)
    assert solved.t_mesh[0] == 0.0 and solved.t_mesh[-1] == pytest.approx(solved.t_min)


@pytest.mark.parametrize("scheme", ["radau5", "quasi-static"])
@pytest.mark.parametrize("resampling", ["mean", "sample"])
def test_replayed_open_loop_the_plant_stops_at_q_ref(solved, scheme: str, resampling: str) -> None:
    params = ArmParameters(payload=solved.payload)
    if resampling == "mean":
        u_seq = solved.sampled_controls(H)
    else:  # the optimal command sampled at the start of every 1 ms step
        n_steps = math.ceil(solved.t_min / H)
        u_seq = solved.control(np.arange(n_steps) * H)
    assert u_seq.shape == (math.ceil(solved.t_min / H), 4)
    assert np.all(np.abs(u_seq) <= 5.0 + 1e-12)
    plant = ArmPlant(params, scheme=scheme, h=H)
    x = plant.initial_state(Q0_HANGING)
    for u in u_seq:
        x = plant.step(x, u, np.zeros(4))
    q_end = plant.output(x)["q"]
    assert np.max(np.abs(np.degrees(q_end - Q_REF))) < 0.5
    # and it stays there: 0.2 s more with the holding command
    for _ in range(200):
        x = plant.step(x, solved.u_hold, np.zeros(4))
    assert np.max(np.abs(np.degrees(plant.output(x)["q"] - Q_REF))) < 0.5


def test_the_mean_resampling_keeps_the_voltage_integral(solved) -> None:
    u_seq = solved.sampled_controls(H)
    n_steps = u_seq.shape[0]
    # the integral of the piecewise-constant optimum over [0, t_min], plus the hold after it
    widths = np.diff(solved.t_mesh)
    exact = widths @ solved.u + (n_steps * H - solved.t_min) * solved.u_hold
    np.testing.assert_allclose(u_seq.sum(axis=0) * H, exact, atol=1e-12)


def test_the_optimum_is_bang_bang_at_the_voltage_limit(solved) -> None:
    # a minimum-time optimum uses the whole command range: some joint sits at the limit
    # (5 V, independent of the module) to within the solver's tolerance, not just inside it
    assert np.max(np.abs(solved.u)) == pytest.approx(5.0, abs=1e-6)
    # and for almost all of the move: the time-critical joints 2 and 3 (60 deg each) are at
    # the limit for more than 90 % of T_min (97-99.5 % with the default mesh)
    widths = np.diff(solved.t_mesh)
    at_limit = np.abs(solved.u[:, 1:3]) > 5.0 - 1e-4
    assert np.all(widths @ at_limit > 0.9 * solved.t_min)


def test_t_min_agrees_with_a_solve_on_a_finer_mesh(solutions) -> None:
    # default mesh (0.002, 1.5, 0.04): 36 intervals; this one halves the end intervals and
    # narrows the middle ones (46 intervals, every end interval and the middle finer)
    fine_mesh = (0.001, 1.5, 0.03)
    fine = minimum_time(Q0_HANGING, Q_REF, payload=0.0, mesh=fine_mesh)
    coarse = solutions[0.0]
    assert fine.t_mesh.size > coarse.t_mesh.size
    assert np.max(np.diff(fine.t_mesh)) < np.max(np.diff(coarse.t_mesh))
    assert np.min(np.diff(fine.t_mesh)) < np.min(np.diff(coarse.t_mesh))
    assert fine.t_min == pytest.approx(coarse.t_min, rel=5e-3)
    assert np.max(np.abs(fine.u)) == pytest.approx(5.0, abs=1e-6)


def test_more_load_takes_longer(solutions) -> None:
    assert solutions[2.0].t_min > solutions[0.0].t_min


def test_scenarios_share_a_solve_per_payload(solutions) -> None:
    conditions = {"a": (0.0, None), "b": (0.0, 2.0)}
    times = scenario_minimum_times(["a", "b"], conditions=conditions)
    assert times["a"] == times["b"] == pytest.approx(solutions[0.0].t_min, rel=1e-9)
    with pytest.raises(ValueError, match="disturbance"):
        scenario_minimum_times(["c"], conditions={"c": (0.0, 0.1)})


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="4 joint angles"):
        minimum_time(np.zeros(3), Q_REF)
    with pytest.raises(ValueError, match="finite"):
        minimum_time(Q0_HANGING, [0.0, float("nan"), 0.0, 0.0])
    with pytest.raises(ValueError, match="unknown scenario"):
        scenario_minimum_times(["moon"])
    with pytest.raises(ValueError, match="cannot be held"):
        minimum_time(Q0_HANGING, np.radians([0.0, 0.0, 0.0, 0.0]), payload=40.0)
    with pytest.raises(ValueError, match="once"):
        minimum_time(Q0_HANGING, Q_REF, ArmParameters(), params=ArmParameters())
    trivial = minimum_time(Q_REF, Q_REF)
    assert trivial.t_min == 0.0


def test_parameters_can_be_given_positionally(solutions) -> None:
    result = minimum_time(Q0_HANGING, Q_REF, ArmParameters(payload=2.0))
    assert result.payload == 2.0
    assert result.t_min == pytest.approx(solutions[2.0].t_min, rel=1e-9)
