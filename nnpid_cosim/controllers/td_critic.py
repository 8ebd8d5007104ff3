"""A learned critic for NNPID-AC: a quadratic action-state value updated by TD(0).

The alternative reading of the paper's critic (``docs/algorithms.md`` 4.6), after its
references 22-24 (Modares et al. 2013, Kiumarsi & Lewis 2015, Skach et al. 2018), where the
critic is a function approximator of the action-state value that learns from the observed
cost, instead of the one-step successor-error model of the default reading. Per joint, in
the actor's normalised inputs :math:`\\bar e = e/c_P`, :math:`\\bar d = d/c_D` and the
normalised command :math:`\\bar u = u/u_{max}`:

.. math::

    Q_\\theta(\\bar e, \\bar d, \\bar u) = \\theta^T\\phi, \\qquad
    \\phi = [\\bar e^2,\\ \\bar d^2,\\ \\bar u^2,\\ \\bar e\\bar d,\\ \\bar e\\bar u,\\
    \\bar d\\bar u,\\ \\bar e,\\ \\bar d,\\ \\bar u,\\ 1]

the general quadratic in (e, d, u) (the linear terms and the constant let the minimising
command hold a load at zero error). Its TD(0) update at sample k, for the transition from
:math:`\\phi_{k-1} = \\phi(\\bar e_{k-1}, \\bar d_{k-1}, \\bar u_{k-1})`, with the stage
cost :math:`c_k = \\tfrac12(\\bar e_k^2 + \\lambda\\bar u_{k-1}^2)` and the expected value of
the successor under the weights' distribution (the cubature points' commands
:math:`U_i`, the :math:`E[V_k(\\hat w)]` of the paper's Eq. 3):

.. math::

    V_k = c_k + \\gamma\\sum_i W_i Q_\\theta(\\bar e_k, \\bar d_k, U_i/u_{max}), \\qquad
    \\delta_k = V_k - \\theta^T\\phi_{k-1}, \\qquad
    \\theta \\leftarrow \\theta + \\alpha\\,\\delta_k\\,\\frac{\\phi_{k-1}}
    {1 + \\phi_{k-1}^T\\phi_{k-1}}

(normalised TD(0), stable in the LMS sense for :math:`0 < \\alpha < 2`). The actor is then
pulled towards the command that minimises the updated critic (the policy-improvement step
of references 23-24): with :math:`a = \\theta_{\\bar u^2}` and
:math:`b = \\theta_{\\bar e\\bar u}\\bar e + \\theta_{\\bar d\\bar u}\\bar d + \\theta_{\\bar u}`,

.. math::

    \\bar u^*_k = \\mathrm{clip}(-b/(2a), -1, 1) \\quad (a > 0), \\qquad
    \\nu_k = u_{max}\\bar u^*_k - \\hat u_k\\ \\text{(V)},

the innovation of the SRCKF measurement update (0 while :math:`a \\le 0`, while the critic
has not seen ``warmup`` samples, and on the first sample).

Functions here are the numpy reference; the CasADi law
(:mod:`~nnpid_cosim.controllers.laws.learning_laws`) computes the same quantities (the
expected value in closed form: :math:`Q` is quadratic in :math:`\\bar u`).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "N_FEATURES",
    "FEATURE_NAMES",
    "CURVATURE_MIN",
    "quadratic_features",
    "td_update",
    "greedy_command",
]

#: number of parameters theta of the quadratic critic per joint
N_FEATURES = 10

#: the features phi in order (normalised e, d, u)
FEATURE_NAMES = ("e^2", "d^2", "u^2", "e*d", "e*u", "d*u", "e", "d", "u", "1")

#: smallest curvature a of Q in u for which the critic proposes a command (dimensionless)
CURVATURE_MIN = 1e-12


def quadratic_features(e: np.ndarray, d: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The features :math:`\\phi(\\bar e, \\bar d, \\bar u)` (module docstring), last axis 10.

    Parameters
    ----------
    e, d, u : numpy.ndarray
        Normalised error :math:`e/c_P`, derivative :math:`d/c_D` and command
        :math:`u/u_{max}` (dimensionless), broadcast against each other.
    """
    e, d, u = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (e, d, u)))
    return np.stack([e * e, d * d, u * u, e * d, e * u, d * u, e, d, u, np.ones_like(e)], axis=-1)


def td_update(
    theta: np.ndarray, phi_prev: np.ndarray, target: np.ndarray, rate: float
) -> tuple[np.ndarray, np.ndarray]:
    """One normalised TD(0) step per joint: the new parameters and the TD error.

    Parameters
    ----------
    theta : numpy.ndarray, shape (J, 10)
        Critic parameters (dimensionless).
    phi_prev : numpy.ndarray, shape (J, 10)
        Features of the previous sample's (e, d, u).
    target : numpy.ndarray, shape (J,)
        :math:`V_k = c_k + \\gamma E[Q(\\cdot)]` (dimensionless).
    rate : float
        Step :math:`\\alpha` in (0, 2).
    """
    delta = target - np.einsum("jf,jf->j", theta, phi_prev)
    norm = 1.0 + np.einsum("jf,jf->j", phi_prev, phi_prev)
    return theta + (rate * delta / norm)[:, None] * phi_prev, delta


def greedy_command(
    theta: np.ndarray, e: np.ndarray, d: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The normalised command minimising :math:`Q_\\theta(\\bar e, \\bar d, \\cdot)` on [-1, 1].

    Returns ``(u_star, valid)``: ``u_star`` is 0 where ``valid`` is False (curvature
    :math:`a \\le` :data:`CURVATURE_MIN`: Q has no minimum in u).
    """
    a = theta[:, 2]
    b = theta[:, 4] * e + theta[:, 5] * d + theta[:, 8]
    valid = a > CURVATURE_MIN
    u_star = np.where(valid, np.clip(-b / (2.0 * np.where(valid, a, 1.0)), -1.0, 1.0), 0.0)
    return u_star, valid
