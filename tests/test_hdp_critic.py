"""The HDP critic of NNPID-AC (``critic="hdp"``): HDP against an exact V, the closed-form
minimiser against a grid, decision instants, both backends and both run modes, refusals.

The compiled law against the numpy oracle (``tests/reference``) step by step along a
measurement path is in ``tests/test_control_laws.py`` (its CASES hold the hdp variants).
"""

from __future__ import annotations

import numpy as np
import pytest
from reference import make_reference, reference_class
from reference.critics import td_update, value_features

from nnpid_cosim.controllers import NNPIDAC, make_controller
from nnpid_cosim.controllers.hdp_critic import (
    HDP_DEFAULTS,
    VALUE_FEATURE_NAMES,
    cost_coefficients,
    decision_samples,
    successor_coefficients,
)
from nnpid_cosim.experiments.ablations import VARIANTS
from nnpid_cosim.plants import Q0_HANGING, Q_REF


def test_features_are_the_six_monomials_in_order():
    named = dict(zip(VALUE_FEATURE_NAMES, value_features(2.0, 3.0), strict=True))
    assert named == {"e^2": 4.0, "d^2": 9.0, "e*d": 6.0, "e": 2.0, "d": 3.0, "1": 1.0}


def test_hdp_recovers_the_exact_value_of_a_linear_loop():
    """x' = m x with the stage cost 1/2 x'^2: V(x) = 1/2 x'^2 + gamma V(x') gives
    V(x) = theta x^2 with theta = m^2 / (2 (1 - gamma m^2))."""
    m, gamma = 0.8, 0.9
    exact = m * m / (2.0 * (1.0 - gamma * m * m))  # 0.7207...
    rng = np.random.default_rng(0)
    theta = np.zeros((1, 6))
    for _ in range(6_000):
        x = rng.uniform(-1.0, 1.0)
        x_next = m * x
        target = 0.5 * x_next**2 + gamma * value_features([x_next], [0.0]) @ theta[0]
        theta, _ = td_update(theta, value_features([x], [0.0]), target, rate=0.5)
    np.testing.assert_allclose(theta[0, [0, 3, 5]], [exact, 0.0, 0.0], atol=1e-6)


def test_closed_form_minimiser_and_expected_cost_match_a_grid():
    """J(U) = 1/2 lambda U^2 + gamma V(successor(U)), evaluated pointwise on a grid."""
    theta = np.array([0.7, 0.05, 0.1, -0.02, 0.03, 0.4])
    lam, gamma = 0.01, 0.9
    coef = successor_coefficients(e=0.3, de=-1e-3, g=2e-4, u1=1.5, u_max=5.0, m=10.0,
                                  ts=1e-3, c_p=1.0, c_d=5.0)  # fmt: skip
    grid = np.linspace(-1.0, 1.0, 200_001)
    succ = value_features(coef[0] + coef[1] * grid, coef[2] + coef[3] * grid)
    j_grid = 0.5 * lam * grid**2 + gamma * succ @ theta
    a, b, c = cost_coefficients(theta, *coef, gamma, lam)
    np.testing.assert_allclose(a * grid**2 + b * grid + c, j_grid, rtol=1e-12, atol=1e-14)
    assert a > 0
    u_star = np.clip(-b / (2 * a), -1, 1)
    assert abs(u_star - grid[np.argmin(j_grid)]) <= 1e-5
    # the successor error after M = 10 samples: e + M (de - g (U - u1)) at U = 0
    assert coef[0] == pytest.approx(0.3 + 10 * (-1e-3 + 2e-4 * 1.5))


def test_decision_period_in_samples_rounds_half_up():
    assert [decision_samples(p, 1e-3) for p in (0.01, 0.0155, 0.02)] == [10.0, 16.0, 20.0]


@pytest.mark.parametrize("backend", ["compiled", "reference"])
def test_the_filter_steps_at_decision_instants_only(backend):
    """Every M = 15 samples: nu is 0 and the weights, S and R are held in between."""
    cls = reference_class(NNPIDAC) if backend == "reference" else NNPIDAC
    ctrl = cls(seed=2, **{**HDP_DEFAULTS, "critic_period": 0.015, "critic_warmup": 0})
    path = Q0_HANGING + np.linspace(0, 0.3, 90)[:, None] * (Q_REF - Q0_HANGING)
    moved = []
    for k, y in enumerate(path):
        before = {key: np.array(ctrl.state[key]) for key in ("w", "S", "R", "theta")}
        ctrl.step_control(Q_REF, y)
        changed = not np.array_equal(before["w"], ctrl.state["w"])
        if k % 15:
            assert np.all(ctrl.state["nu"] == 0.0)
            for key, old in before.items():
                np.testing.assert_array_equal(ctrl.state[key], old, err_msg=f"{key} at {k}")
        moved.append(changed)
    assert all(moved[k] for k in range(15, 90, 15))  # the weights move at every decision


def _variant(backend: str, seed: int, **changes):
    """The registered HDP variant, compiled or stepped by the numpy oracle (``"reference"``)."""
    variant = VARIANTS["nnpid-ac-hdp"]
    make = make_reference if backend == "reference" else make_controller
    return make(variant.controller, seed=seed, **{**variant.options, **changes})


def test_the_ablation_is_registered_with_its_space():
    from nnpid_cosim.controllers.settings import LEARNING_SETTINGS
    from nnpid_cosim.experiments.tuning import get_space

    assert VARIANTS["nnpid-ac-hdp"].options == LEARNING_SETTINGS.get("nnpid-ac-hdp", HDP_DEFAULTS)
    space = get_space("nnpid-ac-hdp")
    assert space.fixed == {"kd_projection": True, "critic": "hdp"}
    assert {"critic_rate", "gamma", "critic_control_weight", "q", "critic_period"} == {
        p.name for p in space.parameters
    }
    ctrl = _variant("compiled", 100)
    assert ctrl.critic == "hdp" and ctrl.critic_control_weight > 0
    assert ctrl.law.diagnostics[-4:] == tuple(f"td_error[{j}]" for j in range(1, 5))
    names = {p.name for p in ctrl.law.parameters}
    assert {"critic_period", "critic_control_weight", "gamma"} <= names and "kappa" not in names


def test_closed_loops_agree_in_both_backends_and_the_critic_learns():
    """The registered variant on no-load for 3 s (seed 0): compiled (accelerated) = the
    numpy oracle (normal mode) to 1e-12, and the HDP error's RMS over the last second is under
    a tenth of that over the first."""
    from nnpid_cosim.experiments.scenarios import run_scenario

    runs = {b: run_scenario("no-load", _variant(b, 0), seed=0, t_end=3.0, mode=mode)
            for b, mode in (("compiled", "accelerated"), ("reference", "normal"))}  # fmt: skip
    assert not any(r.diverged or r.failed for r in runs.values())
    np.testing.assert_allclose(runs["compiled"].q, runs["reference"].q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(runs["compiled"].u, runs["reference"].u, rtol=0, atol=1e-12)
    # the loop's controller replayed on the recorded measurements gives its HDP errors
    run, ctrl = runs["compiled"], _variant("compiled", 0)
    r, y = run.signals["reference.y"].reshape(-1, 4), run.signals["plant.q"].reshape(-1, 4)
    delta = np.empty_like(y)
    for k in range(len(y)):
        np.testing.assert_allclose(ctrl.step_control(r[k], y[k]), run.u[k], rtol=0, atol=1e-12)
        delta[k] = ctrl.state["td_error"]
    first = np.sqrt(np.mean(delta[:1000] ** 2))
    last = np.sqrt(np.mean(delta[-1000:] ** 2))
    assert first > 0 and last < 0.1 * first  # measured: 0.190 -> 0.0037


@pytest.mark.parametrize("scenario", ["no-load", "max-load"])
def test_accelerated_and_normal_mode_are_bit_identical(scenario):
    from nnpid_cosim.experiments.scenarios import run_scenario

    normal = run_scenario(scenario, _variant("compiled", 100), seed=100, t_end=0.25,
                          mode="normal")  # fmt: skip
    fast = run_scenario(scenario, _variant("compiled", 100), seed=100, t_end=0.25,
                        mode="accelerated")  # fmt: skip
    assert fast.signals.mode == "accelerated" and normal.signals.mode == "normal"
    for name in normal.signals.signals:
        np.testing.assert_array_equal(normal.signals[name], fast.signals[name], err_msg=name)
    assert np.ptp(normal.u) > 0


@pytest.mark.parametrize(("options", "message"), [
    ({"critic": "hdp", "gamma": 1.0, "critic_control_weight": 0.01},
     "critic='hdp' needs a discount gamma < 1, got 1.0"),
    ({"critic": "hdp", "gamma": 0.9},
     "critic='hdp' needs a control weight critic_control_weight > 0, got 0.0"),
    ({"critic": "hdp", "gamma": 0.9, "critic_control_weight": -0.1},
     "critic_control_weight must be >= 0, got -0.1"),
    ({"critic": "hdp", "gamma": 0.9, "critic_control_weight": 0.01, "critic_period": 0.005},
     "critic_period must be in [0.01, 0.02] s (a decision period of 10-20 ms), got 0.005"),
    ({"critic": "hdp", "gamma": 0.9, "critic_control_weight": 0.01, "critic_period": 0.03},
     "critic_period must be in [0.01, 0.02] s (a decision period of 10-20 ms), got 0.03"),
    ({"critic": "hdp", "gamma": 0.9, "critic_control_weight": 0.01, "critic_rate": 0.0},
     "critic_rate must be in (0, 2), got 0.0"),
    ({"critic": "hdp", "gamma": 0.9, "critic_control_weight": 0.01, "innovation": "value"},
     "innovation='value' applies to critic='model'; with critic='hdp' the innovation"),
    ({"critic": "hdp", "gamma": 0.9, "critic_control_weight": 0.01, "ts": 0.05,
      "backend": "casadi"},
     "critic_period=0.01 s is under half the sample period ts=0.05 s: the decision period "
     "needs at least one sample"),
])  # fmt: skip
def test_bad_hdp_settings_are_refused_with_the_setting_named(options, message):
    with pytest.raises(ValueError) as info:
        NNPIDAC(**options)
    assert str(info.value).startswith(message)
