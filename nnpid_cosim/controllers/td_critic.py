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

The CasADi law (:mod:`~nnpid_cosim.controllers.laws.learning_laws`) computes these
quantities (the expected value in closed form: :math:`Q` is quadratic in :math:`\\bar u`);
this module holds the critic's constants.
"""

from __future__ import annotations

__all__ = [
    "N_FEATURES",
    "FEATURE_NAMES",
    "CURVATURE_MIN",
]

#: number of parameters theta of the quadratic critic per joint
N_FEATURES = 10

#: the features phi in order (normalised e, d, u)
FEATURE_NAMES = ("e^2", "d^2", "u^2", "e*d", "e*u", "d*u", "e", "d", "u", "1")

#: smallest curvature a of Q in u for which the critic proposes a command (dimensionless)
CURVATURE_MIN = 1e-12


def __getattr__(name: str):
    """A removed numpy step names where it went (:mod:`~nnpid_cosim.controllers.removed`)."""
    from .removed import removed

    raise removed(__name__, name)
