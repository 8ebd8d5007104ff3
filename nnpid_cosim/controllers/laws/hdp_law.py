"""The HDP critic of NNPID-AC (``critic="hdp"``) as a per-joint CasADi law fragment.

The equations are those of :mod:`~nnpid_cosim.controllers.hdp_critic` (the numpy
reference, which evaluates the cost of every cubature point separately): here the expected
cost :math:`\\sum_i W_i J_i` is formed in closed form, since :math:`J` is quadratic in the
normalised command, :math:`\\sum_i W_i J_i = a(\\bar u^2 + \\sigma^2/u_{max}^2) + b\\bar u + c`
with :math:`\\bar u = \\hat u/u_{max}` and :math:`\\sigma^2` the points' spread (the weights
sum to 1). :func:`nnpid_ac_spec <nnpid_cosim.controllers.laws.learning_laws.nnpid_ac_spec>`
calls :func:`hdp_critic` at step 6-7 and :func:`hold_filter` after the measurement update.
"""

from __future__ import annotations

import casadi as ca

from ..hdp_critic import cost_coefficients, successor_coefficients
from ..td_critic import CURVATURE_MIN
from .base import _Param
from .common import INF
from .symbolic import clip

__all__ = ["hdp_params", "hdp_critic", "hold_filter", "value_features"]


def hdp_params(ctrl) -> list[_Param]:
    """The numeric settings of the HDP critic (entries of ``p``)."""
    return [
        _Param("gamma", ctrl.gamma, "1", 0.0, 1.0, "critic discount gamma", upper_open=True),
        _Param("critic_rate", ctrl.critic_rate, "1", 0.0, 2.0, "normalised HDP step alpha",
               lower_open=True, upper_open=True),
        _Param("critic_control_weight", ctrl.critic_control_weight, "1", 0.0, INF,
               "weight lambda of (u/u_max)^2 in the stage cost", lower_open=True),
        _Param("critic_warmup", ctrl.critic_warmup, "samples", 0.0, INF,
               "samples the critic learns before it moves the actor"),
        _Param("critic_period", ctrl.critic_period, "s", 0.01, 0.02,
               "decision period T_c of the critic and the filter"),
    ]  # fmt: skip


def value_features(e, d) -> list:
    """The features psi of :mod:`~nnpid_cosim.controllers.hdp_critic` of one joint."""
    return [e * e, d * d, e * d, e, d, ca.SX(1.0)]


def _dot(a: list, b: list):
    acc = a[0] * b[0]
    for ai, bi in zip(a[1:], b[1:], strict=True):
        acc = acc + ai * bi
    return acc


def hdp_critic(state, e, de, x, g, stats, p):
    """The HDP critic for one joint: ``(nu, value, new, decide)``.

    ``e`` (rad) and ``de`` (rad per sample) are the error and its change as the model
    critic reads them, ``x`` the actor's normalised inputs, ``g`` the sensitivity (rad/V),
    ``stats`` the points' mean command and spread; ``new`` holds theta, psi and td_error,
    and ``decide`` is 1 at decision instants (every M samples), 0 between them, where
    everything is held and nu is 0.
    """
    u_max, gamma, lam = p["u_max"], p["gamma"], p["critic_control_weight"]
    n_samples = state["n_samples"]
    m = ca.floor(p["critic_period"] / p["ts"] + 0.5)
    decide = ca.fmod(n_samples, m) == 0.0
    e_n, d_n = x[0], x[2]
    theta_old, psi_old = state["theta"], state["psi"]
    psi = value_features(e_n, d_n)
    u1 = state["u1"] / u_max
    target = 0.5 * (e_n * e_n + lam * u1 * u1) + gamma * _dot(theta_old, psi)
    learn = ca.logic_and(decide, n_samples >= 1.0)
    delta = ca.if_else(learn, target - _dot(theta_old, psi_old), 0.0)
    step = p["critic_rate"] * delta / (1.0 + _dot(psi_old, psi_old))
    theta = [theta_old[i] + step * psi_old[i] for i in range(len(theta_old))]
    c_p, c_d = p["c_P"], p["c_D"]
    ae, be, ad, bd = successor_coefficients(e, de, g, state["u1"], u_max, m, p["ts"], c_p, c_d)
    a, b, c = cost_coefficients(theta, ae, be, ad, bd, gamma, lam)
    u_bar = stats["u_hat"] / u_max
    value = a * (u_bar * u_bar + stats["spread"] / (u_max * u_max)) + b * u_bar + c
    valid = a > CURVATURE_MIN
    u_star = clip(-b / (2.0 * ca.if_else(valid, a, 1.0)), -1.0, 1.0)
    active = ca.logic_and(ca.logic_and(valid, n_samples >= p["critic_warmup"]), decide)
    nu = ca.if_else(active, u_max * u_star - stats["u_hat"], 0.0)
    new = {
        "theta": [ca.if_else(decide, theta[i], theta_old[i]) for i in range(len(theta))],
        "psi": [ca.if_else(decide, psi[i], psi_old[i]) for i in range(len(psi))],
        "td_error": ca.if_else(decide, delta, state["td_error"]),
    }
    return nu, ca.if_else(decide, value, state["value"]), new, decide


def hold_filter(decide, state, w, upd, r_new, k):
    """Between decision instants the filter does not step: ``(w, upd, r_new, k)`` with
    the weights, the square root, R, k and the guard/downdate counts of ``state``."""
    n = len(w)
    w_new = [ca.if_else(decide, upd["w"][i], w[i]) for i in range(n)]
    s_new = [[ca.if_else(decide, upd["S"][i][j], state["S"][i][j]) if j <= i else ca.SX(0.0)
              for j in range(n)] for i in range(n)]  # fmt: skip
    held = dict(upd, w=w_new, S=s_new)
    held["fired"] = ca.if_else(decide, upd["fired"], 0.0)
    held["failed"] = ca.if_else(decide, upd["failed"], 0.0)
    return held, ca.if_else(decide, r_new, state["R"]), ca.if_else(decide, k, state["k"])
