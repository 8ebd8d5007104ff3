"""The learned critic of NNPID-AC (``critic="td"``): TD(0) against an exact Q, steps by hand.

* the numpy pieces (features, normalised TD(0), the minimising command) recover the exact
  action-state value of a scalar linear system under a fixed policy, which is quadratic
  in (x, u) and known in closed form;
* one controller step, compiled and in the numpy oracle, against a hand computation, point
  by point;
* settings that make no sense for a TD critic are refused with the setting named.

The compiled law against the numpy oracle (``tests/reference``) along a measurement path is
in ``tests/test_control_laws.py``; the closed loops of the registered variant, compiled and in
the oracle, are here.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference import make_reference, reference_class
from reference.critics import greedy_command, quadratic_features, td_update

from nnpid_cosim.controllers import NNPIDAC, make_controller
from nnpid_cosim.controllers.td_critic import FEATURE_NAMES
from nnpid_cosim.plants import Q0_HANGING, Q_REF


def test_features_are_the_ten_monomials_in_order():
    phi = quadratic_features(2.0, 3.0, 5.0)
    named = dict(zip(FEATURE_NAMES, phi, strict=True))
    assert named == {"e^2": 4.0, "d^2": 9.0, "u^2": 25.0, "e*d": 6.0, "e*u": 10.0,
                     "d*u": 15.0, "e": 2.0, "d": 3.0, "u": 5.0, "1": 1.0}  # fmt: skip


def test_td0_recovers_the_exact_action_value_of_a_linear_system():
    """x' = a x + b u under the policy u = -k x, cost 1/2 x'^2 of the transition.

    Q(x, u) = 1/2 x'^2 + gamma Q(x', -k x') with x' = a x + b u gives
    Q(x, u) = (a x + b u)^2 / (2 (1 - gamma m^2)), m = a - b k, and the minimising command
    u* = -a x / b (dead-beat). Exploration: u = -k x + noise; targets use the policy's action.
    """
    a, b, k, gamma = 0.9, 0.5, 0.6, 0.8
    m = a - b * k
    scale = 1.0 / (2.0 * (1.0 - gamma * m * m))
    exact = np.zeros(10)
    exact[0], exact[2], exact[4] = a * a * scale, b * b * scale, 2 * a * b * scale

    rng = np.random.default_rng(0)
    theta = np.zeros((1, 10))
    x = 1.0
    for t in range(60_000):
        if t % 50 == 0:
            x = rng.uniform(-1, 1)  # restart: keep the data exciting
        u = -k * x + 0.3 * rng.standard_normal()
        x_next = a * x + b * u
        phi = quadratic_features([x], [0.0], [u])
        target = 0.5 * x_next**2 + gamma * (
            quadratic_features([x_next], [0.0], [-k * x_next]) @ theta[0]
        )
        theta, _ = td_update(theta, phi, target, rate=0.2)
        x = x_next
    used = [0, 2, 4, 6, 8, 9]  # the d features are zero here and never move
    np.testing.assert_allclose(theta[0, used], exact[used], atol=2e-3)
    u_star, valid = greedy_command(theta, np.array([0.4]), np.array([0.0]))
    assert valid[0]
    np.testing.assert_allclose(u_star, [-a * 0.4 / b], atol=2e-2)  # = -0.72, inside [-1, 1]


def test_minimising_command_is_clipped_and_needs_a_positive_curvature():
    theta = np.zeros((3, 10))
    theta[:, 2] = [1.0, 1.0, -1.0]  # a = curvature in u
    theta[:, 4] = [-1.0, -10.0, 1.0]  # b = theta_eu e
    u_star, valid = greedy_command(theta, np.ones(3), np.zeros(3))
    np.testing.assert_array_equal(valid, [True, True, False])
    np.testing.assert_allclose(u_star, [0.5, 1.0, 0.0])


def _by_hand(ctrl, state, r, y):
    """nu, V and theta of one TD step, point by point from the module's equations (the
    regressors z, d of this sample are taken from the controller: tested elsewhere)."""
    c_p, c_i, c_d = ctrl.actor.scales
    s = np.linalg.cholesky(state["S"] @ np.swapaxes(state["S"], -1, -2) + ctrl.q * np.eye(6))
    e, z, d = r - y, ctrl.state["z"], ctrl.state["d"]
    nu, value, theta_new = np.zeros(4), np.zeros(4), state["theta"].copy()
    for j in range(4):
        e_n, d_n = e[j] / c_p, d[j] / c_d
        th = state["theta"][j]
        u_hat, expected = 0.0, 0.0
        for xi, wt in zip(ctrl.xi, ctrl.rule_weights, strict=True):
            point = state["w"][j] + s[j] @ xi
            v = sum(point[3 + i] * np.tanh(0.5 * point[i] * inp)
                    for i, inp in enumerate((e_n, z[j] / c_i, d_n)))  # fmt: skip
            u_i = float(np.clip(ctrl.u_max * v, -ctrl.u_max, ctrl.u_max))
            u_hat += wt * u_i
            un = u_i / ctrl.u_max
            expected += wt * (th[0] * e_n**2 + th[1] * d_n**2 + th[2] * un**2
                              + th[3] * e_n * d_n + th[4] * e_n * un + th[5] * d_n * un
                              + th[6] * e_n + th[7] * d_n + th[8] * un + th[9])  # fmt: skip
        u1 = state["u1"][j] / ctrl.u_max
        value[j] = 0.5 * (e_n**2 + ctrl.critic_control_weight * u1**2) + ctrl.gamma * expected
        phi = state["phi"][j]
        delta = value[j] - th @ phi
        theta_new[j] = th + ctrl.critic_rate * delta * phi / (1.0 + phi @ phi)
        a, b = theta_new[j, 2], theta_new[j, 4] * e_n + theta_new[j, 5] * d_n + theta_new[j, 8]
        if a > 0:
            nu[j] = ctrl.u_max * min(max(-b / (2 * a), -1.0), 1.0) - u_hat
    return nu, value, theta_new


@pytest.mark.parametrize("backend", ["compiled", "reference"])
def test_one_td_step_by_hand(backend):
    cls = reference_class(NNPIDAC) if backend == "reference" else NNPIDAC
    ctrl = cls(seed=7, critic="td", gamma=0.95, critic_rate=0.3, critic_control_weight=0.2,
               critic_warmup=20, kd_projection=True)  # fmt: skip
    path = Q0_HANGING + np.linspace(0, 0.3, 60)[:, None] * (Q_REF - Q0_HANGING)
    for y in path:
        ctrl.step_control(Q_REF, y)
    state = {k: np.array(v) for k, v in ctrl.state.items()}
    assert np.all(np.abs(state["theta"]) > 0)  # the critic has learned something
    assert ctrl.regressor_settings.anti_windup and np.all(np.abs(state["u1"]) < ctrl.u_max)
    y = path[-1] + np.array([0.01, -0.02, 0.015, 0.005])
    ctrl.step_control(Q_REF, y)
    nu, value, theta = _by_hand(ctrl, state, Q_REF, y)
    np.testing.assert_allclose(ctrl.state["nu"], nu, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ctrl.state["value"], value, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(ctrl.state["theta"], theta, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(
        ctrl.diagnostics["td_error[1]"], value[0] - state["theta"][0] @ state["phi"][0], rtol=1e-9
    )


@pytest.mark.parametrize("backend", ["compiled", "reference"])
def test_warmup_keeps_the_actor_still(backend):
    """Before critic_warmup samples the innovation is 0: the weights move only by q."""
    cls = reference_class(NNPIDAC) if backend == "reference" else NNPIDAC
    ctrl = cls(seed=1, critic="td", gamma=0.9, critic_warmup=50, q=0.0)
    w0 = ctrl.weights
    for y in Q0_HANGING + np.linspace(0, 0.2, 50)[:, None] * (Q_REF - Q0_HANGING):
        ctrl.step_control(Q_REF, y)
        assert np.all(ctrl.state["nu"] == 0.0)
    np.testing.assert_array_equal(ctrl.weights, w0)
    ctrl.step_control(Q_REF, Q0_HANGING + 0.2 * (Q_REF - Q0_HANGING))
    assert np.any(ctrl.state["nu"] != 0.0) or np.all(ctrl.state["theta"][:, 2] <= 0)


@pytest.mark.parametrize(("options", "message"), [
    ({"critic": "learned"}, "unknown critic 'learned'; accepted: 'model', 'td', 'hdp'"),
    ({"critic": "td", "gamma": 1.0}, "critic='td' needs a discount gamma < 1, got 1.0"),
    ({"critic": "td", "gamma": 0.9, "innovation": "value"},
     "innovation='value' applies to critic='model'"),
    ({"critic": "td", "gamma": 0.9, "critic_rate": 2.0}, "critic_rate must be in (0, 2)"),
    ({"critic": "td", "gamma": 0.9, "critic_control_weight": -1.0},
     "critic_control_weight must be >= 0"),
    ({"critic": "td", "gamma": 0.9, "critic_warmup": float("nan")},
     "critic_warmup must be >= 0 samples"),
])  # fmt: skip
def test_bad_td_settings_are_refused_with_the_setting_named(options, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        NNPIDAC(**options)


def _variant(backend: str, seed: int, **changes):
    from nnpid_cosim.experiments.ablations import VARIANTS

    variant = VARIANTS["nnpid-ac-td"]
    options = {**variant.options, **changes}
    make = make_reference if backend == "reference" else make_controller
    return make(variant.controller, seed=seed, **options)


def test_registered_variant_is_the_tuned_learned_critic():
    from nnpid_cosim.controllers.settings import LEARNING_SETTINGS, TUNING_RECORD
    from nnpid_cosim.experiments.tuning import get_space

    ctrl = _variant("compiled", 100)
    assert ctrl.critic == "td" and ctrl.kd_projection and 0 < ctrl.gamma < 1
    tuned = LEARNING_SETTINGS["nnpid-ac-td"]
    assert {k: getattr(ctrl, k) for k in ("critic_rate", "gamma", "q")} == {
        k: tuned[k] for k in ("critic_rate", "gamma", "q")
    }
    assert TUNING_RECORD["nnpid-ac-td"]["budget"] == TUNING_RECORD["nnpid-ac"]["budget"]
    assert get_space("nnpid-ac-td").fixed == {"kd_projection": True, "critic": "td"}
    assert ctrl.law.diagnostics[-4:] == tuple(f"td_error[{j}]" for j in range(1, 5))
    names = [p.name for p in ctrl.law.parameters]
    assert {"critic_rate", "critic_warmup", "gamma"} <= set(names) and "kappa" not in names


@pytest.mark.parametrize("scenario", ["no-load", "max-load"])
def test_learned_critic_closed_loops_agree_in_both_backends(scenario):
    """The variant with q = 1e-6, compiled (accelerated) and in the numpy oracle (normal
    mode), against the arm for 5 s (seed 100).

    With the registered q (about 0.9 per sample) the weights random-walk so fast that a
    round-off difference flips a branch (the guard, a clip) after about 0.5 s and the two
    loops part; the registered settings are compared step by step from the same state in
    ``tests/test_control_laws.py`` instead.
    """
    from nnpid_cosim.experiments.scenarios import run_scenario

    runs = {b: run_scenario(scenario, _variant(b, 100, q=1e-6), seed=100, mode=mode)
            for b, mode in (("compiled", "accelerated"), ("reference", "normal"))}  # fmt: skip
    assert not any(r.diverged or r.failed for r in runs.values())
    np.testing.assert_allclose(runs["compiled"].q, runs["reference"].q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(runs["compiled"].u, runs["reference"].u, rtol=0, atol=1e-7)
    assert np.ptp(runs["reference"].u) > 1.0  # the loop moved
