"""NNPID-AC's sample step in numpy, with its three critics: the oracle of ``nnpid_ac_spec``.

The maths is in :mod:`nnpid_cosim.controllers.nnpid_ac` (the model critic),
:mod:`~nnpid_cosim.controllers.td_critic` and :mod:`~nnpid_cosim.controllers.hdp_critic`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from nnpid_cosim.constants import N_JOINTS
from nnpid_cosim.controllers.hdp_critic import (
    cost_coefficients,
    decision_samples,
    successor_coefficients,
)
from nnpid_cosim.controllers.td_critic import CURVATURE_MIN
from nnpid_cosim.estimation.algebra import cubature_points
from nnpid_cosim.estimation.updates import sr_update_scalar_structured

from .actor import evaluate
from .critics import greedy_command, quadratic_features, td_update, value_features
from .learners import filtered_diagnostic_arrays, inputs, project, store_history, time_update

__all__ = ["step", "diagnostic_arrays", "critic_free_innovation"]


def step(
    ctrl, state: Mapping[str, np.ndarray], r: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """NNPID-AC's command (V) and new state (the numbered steps of ``docs/algorithms.md`` 4.3)."""
    w = state["w"]
    # 1.-2. regressors (anti-windup with the sign of w1_2 w2_2) and plant sensitivity
    rho, x, a2, g, new = inputs(ctrl, state, r, y, ctrl.integral == "recurrence")
    # 3. time update
    s = time_update(ctrl, state["S"])
    # 4.-5. cubature points X_i = w + S xi_i and the actor at every point (J, m)
    pts = cubature_points(w, s, ctrl.xi)
    u_pts = evaluate(ctrl.actor, pts, x[:, None, :], None if a2 is None else a2[:, None])[0]
    # 6.-7. critic and innovation
    decide = True  # the filter steps (every sample except between HDP decisions)
    if ctrl.critic == "td":
        nu, value, td_state = _td_critic(ctrl, state, x, u_pts)
    elif ctrl.critic == "hdp":
        nu, value, td_state, decide = _hdp_critic(ctrl, state, rho, x, g, u_pts)
    else:
        nu, value = _model_critic(ctrl, state, rho, g, u_pts)
        td_state = {}
    # 8. adaptive R (Eq. 15 with a floor and optional fading)
    k = state["k"][0] + 1.0
    d_k = 1.0 / k if ctrl.r_fading is None else max(1.0 / k, 1.0 - ctrl.r_fading)
    r_new = np.maximum(state["R"] + d_k * (nu**2 - state["R"]), ctrl.r_min)
    # 9.-11. SRCKF measurement update with the guard and the rank-one downdate
    w_new, s_new, _, _, fired, failed, _ = sr_update_scalar_structured(
        w, s, ctrl.xi, ctrl.rule_weights, u_pts, r_new, nu, ctrl.guard_eps
    )
    if not decide:  # HDP between decision instants: no filter step
        w_new, s_new, r_new, k = w, state["S"], state["R"], state["k"][0]
        fired, failed = 0.0 * fired, 0.0 * failed
    # 12. optional projection to an effective Kd >= 0
    w_new = project(ctrl, w_new)
    # 13. command with the posterior weights
    u, v, pre = evaluate(ctrl.actor, w_new, x, a2)
    new["v_prev"] = v
    store_history(new, state, y, u, g)
    new.update(w=w_new, S=s_new, R=r_new, k=np.array([k]), value=value, nu=nu)
    new["a2"] = pre[:, 1] if a2 is not None else state["a2"]
    new["guard_events"] = state["guard_events"] + fired
    new["downdate_failures"] = state["downdate_failures"] + failed
    if ctrl.critic == "td":
        td_state["phi"] = quadratic_features(x[:, 0], x[:, 2], u / ctrl.u_max)
    new.update(td_state)
    return u, new


def critic_free_innovation(ctrl, e: np.ndarray) -> np.ndarray:
    """The innovation without the critic's lookahead (H = 0) for errors ``e`` (rad), in V.

    ``signed``: :math:`\\kappa s e`; ``value``: :math:`\\kappa (1+\\gamma) e^2/2`;
    ``signed-sqrt``: :math:`\\kappa s e \\sqrt{1+\\gamma}`; the learned critics: 0.
    """
    e = np.asarray(e, dtype=float)
    if ctrl.critic in ("td", "hdp"):
        return np.zeros_like(e)
    s = np.sign(ctrl.sensitivity_settings.g0)
    if ctrl.innovation == "signed":
        return ctrl.kappa * s * e
    if ctrl.innovation == "value":
        return ctrl.kappa * (1.0 + ctrl.gamma) * 0.5 * e**2
    return ctrl.kappa * s * e * np.sqrt(1.0 + ctrl.gamma)


def diagnostic_arrays(ctrl, state: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Gains, R (V^2), the counters, the innovation nu and its critic's part (V), and the
    learned critics' TD error."""
    out = filtered_diagnostic_arrays(ctrl, state)
    out = {"kp": out["kp"], "ki": out["ki"], "kd": out["kd"], "R": state["R"],
           "guard_events": out["guard_events"],
           "downdate_failures": out["downdate_failures"], "nu": state["nu"],
           "nu_critic": state["nu"] - critic_free_innovation(ctrl, state["e_prev"])}  # fmt: skip
    if ctrl.critic in ("td", "hdp"):
        out["td_error"] = state["td_error"]
    return out


def _model_critic(ctrl, state, rho, g, u_pts):
    """Steps 6-7: successor errors per point, the value V_k (rad^2) and nu_k (V)."""
    wts = ctrl.rule_weights
    e = rho[:, 0]
    if ctrl.regressor_settings.derivative == "error":
        de = rho[:, 2] * ctrl.ts
    else:
        de = e - state["e_prev"] if state["started"][0] > 0.0 else 0.0 * e
    e_hat = e[:, None] + ctrl.horizon * (de[:, None] - g[:, None] * (u_pts - state["u1"][:, None]))
    e_bar = e_hat @ wts
    value = 0.5 * e**2 + ctrl.gamma * ((0.5 * e_hat**2) @ wts)
    # s_k = sgn g0, the actuator polarity: the estimator keeps it
    sign = np.sign(ctrl.sensitivity_settings.g0)
    if ctrl.innovation == "signed":
        nu = ctrl.kappa * sign * e_bar
    elif ctrl.innovation == "value":
        nu = ctrl.kappa * value
    else:
        nu = ctrl.kappa * np.sign(sign * e_bar) * np.sqrt(2.0 * value)
    return nu, value


def _td_critic(ctrl, state, x, u_pts):
    """The TD(0) critic: nu_k (V), V_k and the critic's new state (theta, td_error; phi is
    stored after the command)."""
    e_n, d_n, u_max = x[:, 0], x[:, 2], ctrl.u_max
    theta = state["theta"]
    # expected successor value over the cubature points (evaluated point by point)
    q_pts = np.einsum(
        "jmf,jf->jm", quadratic_features(e_n[:, None], d_n[:, None], u_pts / u_max), theta
    )
    cost = 0.5 * (e_n**2 + ctrl.critic_control_weight * (state["u1"] / u_max) ** 2)
    target = cost + ctrl.gamma * (q_pts @ ctrl.rule_weights)
    n_samples = state["n_samples"][0]
    if n_samples >= 1.0:
        theta, delta = td_update(theta, state["phi"], target, ctrl.critic_rate)
    else:
        delta = np.zeros(N_JOINTS)
    u_star, valid = greedy_command(theta, e_n, d_n)
    active = valid & (n_samples >= ctrl.critic_warmup)
    nu = np.where(active, u_max * u_star - u_pts @ ctrl.rule_weights, 0.0)
    return nu, target, {"theta": theta, "td_error": delta}


def _hdp_critic(ctrl, state, rho, x, g, u_pts):
    """The HDP critic: nu (V), the value sum_i W_i J_i, the critic's new state (theta, psi,
    td_error) and whether this sample is a decision instant. Between decision instants
    everything is held and nu = 0."""
    e_n, d_n, u_max, lam = x[:, 0], x[:, 2], ctrl.u_max, ctrl.critic_control_weight
    n_samples = state["n_samples"][0]
    m = decision_samples(ctrl.critic_period, ctrl.ts)
    if math.fmod(n_samples, m) != 0.0:
        held = {k: state[k] for k in ("theta", "psi", "td_error")}
        return np.zeros(N_JOINTS), state["value"], held, False
    psi = value_features(e_n, d_n)
    theta = state["theta"]
    cost = 0.5 * (e_n**2 + lam * (state["u1"] / u_max) ** 2)
    target = cost + ctrl.gamma * np.einsum("jf,jf->j", theta, psi)
    if n_samples >= 1.0:
        theta, delta = td_update(theta, state["psi"], target, ctrl.critic_rate)
    else:
        delta = np.zeros(N_JOINTS)
    de = _error_change(ctrl, state, rho)
    c_p, _, c_d = ctrl.actor.scales
    ae, be, ad, bd = successor_coefficients(rho[:, 0], de, g, state["u1"], u_max, m,
                                            ctrl.ts, c_p, c_d)  # fmt: skip
    # the cost J_i of every point's command, point by point
    un = u_pts / u_max
    succ = value_features(ae[:, None] + be[:, None] * un, ad[:, None] + bd[:, None] * un)
    j_pts = 0.5 * lam * un**2 + ctrl.gamma * np.einsum("jmf,jf->jm", succ, theta)
    a, b, _ = cost_coefficients(theta.T, ae, be, ad, bd, ctrl.gamma, lam)
    valid = a > CURVATURE_MIN
    u_star = np.where(valid, np.clip(-b / (2.0 * np.where(valid, a, 1.0)), -1.0, 1.0), 0.0)
    active = valid & (n_samples >= ctrl.critic_warmup)
    nu = np.where(active, u_max * u_star - u_pts @ ctrl.rule_weights, 0.0)
    new = {"theta": theta, "psi": psi, "td_error": delta}
    return nu, j_pts @ ctrl.rule_weights, new, True


def _error_change(ctrl, state, rho):
    """The error's change over the last sample (rad), as the model critic reads it."""
    e = rho[:, 0]
    if ctrl.regressor_settings.derivative == "error":
        return rho[:, 2] * ctrl.ts
    return e - state["e_prev"] if state["started"][0] > 0.0 else 0.0 * e
