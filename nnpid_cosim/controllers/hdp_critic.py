"""The HDP critic of NNPID-AC: a quadratic state value learned at decision instants.

The heuristic-dynamic-programming reading of the paper's critic (``docs/algorithms.md``
4.8): the critic learns a state value :math:`V(e, \\dot e)` and the actor is pulled to the
command that minimises the control cost plus the discounted value at the one-step
successors of the cubature points, the :math:`E[V_{k+1}(\\hat w)]` of the paper's Eq. 3.
Per joint, in the actor's normalised inputs :math:`\\bar e = e/c_P` and
:math:`\\bar d = d/c_D` and the normalised command :math:`\\bar u = u/u_{max}`:

.. math::

    V_\\theta(\\bar e, \\bar d) = \\theta^T\\psi, \\qquad
    \\psi = [\\bar e^2,\\ \\bar d^2,\\ \\bar e\\bar d,\\ \\bar e,\\ \\bar d,\\ 1]

with :math:`\\theta_0 = [\\tfrac12, 0, 0, 0, 0, 0]` (the stage cost's own error term, a
positive-definite start). The critic and the actor's measurement update act at decision
instants only, every :math:`M = \\mathrm{round}(T_c/T_s)` samples (:math:`T_c` =
``critic_period``, 10-20 ms). At decision instant j (sample k), with the stage cost
:math:`c_j = \\tfrac12(\\bar e_j^2 + \\lambda\\bar u_{k-1}^2)`, :math:`\\lambda > 0`:

.. math::

    \\delta_j = c_j + \\gamma V_\\theta(\\psi_j) - \\theta^T\\psi_{j-1}, \\qquad
    \\theta \\leftarrow \\theta + \\alpha\\,\\delta_j\\,\\frac{\\psi_{j-1}}
    {1 + \\psi_{j-1}^T\\psi_{j-1}}

(normalised HDP, :math:`0 < \\alpha < 2`). The successor of the cubature point i's command
:math:`U_i` after one decision period, through the model of the default critic
(:math:`\\Delta e_k` the error's change per sample, :math:`\\hat g_k` the sensitivity):

.. math::

    s_i = \\Delta e_k - \\hat g_k(U_i - u_{k-1}), \\qquad
    \\hat e_i = e_k + M s_i, \\qquad \\hat d_i = s_i / T_s,

and its cost :math:`J_i = \\tfrac12\\lambda\\bar U_i^2 + \\gamma V_\\theta(\\hat e_i/c_P,
\\hat d_i/c_D)`. Both successors are affine in :math:`\\bar U`, so
:math:`J(\\bar U) = a\\bar U^2 + b\\bar U + c` and

.. math::

    \\bar u^* = \\mathrm{clip}(-b/(2a), -1, 1) \\quad (a > 0), \\qquad
    \\nu_j = u_{max}\\bar u^* - \\hat u\\ \\text{(V)},

the innovation of the SRCKF measurement update (0 while :math:`a \\le 0` or before
``critic_warmup`` samples). The ``value`` diagnostic is :math:`\\sum_i W_i J_i`. Between
decision instants there is no filter step at all (no time update, no measurement update, R
and the weights held); the command is the actor's with the held weights.

The CasADi law (:mod:`~nnpid_cosim.controllers.laws.hdp_law`) computes these quantities;
this module holds the critic's constants and the two coefficient maps it shares with the
law (they work on numpy arrays and CasADi expressions alike).
"""

from __future__ import annotations

import math

__all__ = [
    "N_VALUE_FEATURES",
    "VALUE_FEATURE_NAMES",
    "THETA0",
    "PERIOD_RANGE",
    "HDP_DEFAULTS",
    "decision_samples",
    "successor_coefficients",
    "cost_coefficients",
]

#: number of parameters theta of the state value per joint
N_VALUE_FEATURES = 6

#: the features psi in order (normalised e, d)
VALUE_FEATURE_NAMES = ("e^2", "d^2", "e*d", "e", "d", "1")

#: the initial critic parameters of every joint: V = e^2/2 (dimensionless)
THETA0 = (0.5, 0.0, 0.0, 0.0, 0.0, 0.0)

#: accepted decision periods ``critic_period`` (s), both ends included
PERIOD_RANGE = (0.01, 0.02)

#: the settings of the ``nnpid-ac-hdp`` ablation until a tuning run registers its own
HDP_DEFAULTS = {
    "critic": "hdp",
    "kd_projection": True,
    "gamma": 0.9,
    "critic_rate": 0.1,
    "critic_control_weight": 0.01,
    "critic_period": 0.02,
    "q": 0.5,
}


def decision_samples(period: float, ts: float) -> float:
    """:math:`M = \\mathrm{round}(T_c/T_s)` samples (half up), as a float.

    Parameters
    ----------
    period : float
        Decision period :math:`T_c` (s).
    ts : float
        Sample period :math:`T_s` (s).
    """
    return float(math.floor(period / ts + 0.5))


def successor_coefficients(e, de, g, u1, u_max, m, ts, c_p, c_d):
    """The normalised successors as affine maps of :math:`\\bar U`: ``(ae, be, ad, bd)``.

    :math:`\\hat e_i/c_P = a_e + b_e\\bar U_i` and :math:`\\hat d_i/c_D = a_d + b_d\\bar U_i`
    (module docstring). ``e`` (rad), ``de`` (rad per sample), ``g`` (rad/V), ``u1`` (V),
    ``u_max`` (V), ``m`` (samples), ``ts`` (s), ``c_p`` (rad), ``c_d`` (rad/s); works on
    numpy arrays and CasADi expressions alike.
    """
    s0 = de + g * u1  # the successor's per-sample change at U = 0
    slope = -g * u_max  # its change per unit of U/u_max
    return (e + m * s0) / c_p, m * slope / c_p, s0 / (ts * c_d), slope / (ts * c_d)


def cost_coefficients(theta, ae, be, ad, bd, gamma, weight):
    """:math:`J(\\bar U) = a\\bar U^2 + b\\bar U + c` from the critic ``theta`` (6 rows).

    ``theta`` is indexable by feature (numpy rows or a list of CasADi expressions);
    ``gamma`` the discount and ``weight`` the control weight :math:`\\lambda`.
    """
    t = theta
    a = 0.5 * weight + gamma * (t[0] * be * be + t[1] * bd * bd + t[2] * be * bd)
    b = gamma * (
        2.0 * t[0] * ae * be + 2.0 * t[1] * ad * bd + t[2] * (ae * bd + ad * be)
        + t[3] * be + t[4] * bd
    )  # fmt: skip
    c = gamma * (t[0] * ae * ae + t[1] * ad * ad + t[2] * ae * ad + t[3] * ae + t[4] * ad + t[5])
    return a, b, c


def __getattr__(name: str):
    """A removed numpy step names where it went (:mod:`~nnpid_cosim.controllers.removed`)."""
    from .removed import removed

    raise removed(__name__, name)
