"""GradientNNPID: the PID-like network trained online by sign-Jacobian gradient descent.

The NNPID baseline of the paper ([15]; Cong & Liang 2009, IEEE TIE 56(10)), in the form of
Shu's PIDNN (``docs/algorithms.md`` 3): per joint the PID-like network of
:mod:`~nnpid_cosim.controllers.actor` with saturating-linear neurons ("satlin"), the input
weights tied to the error (:math:`w_{1j} = -w_{2j}`, so the network sees :math:`e = r - y`;
``docs/algorithms.md`` 3.4 recommends the tie because learning the two input rows separately
creates a steady-state offset), initialised from the PID gains (the paper: "the initial
weights are taken from the tuning method similar to the classical PID controller").

Learning rule (online, m = 1), criterion :math:`J_k = \\tfrac12 e_k^2`: the error
:math:`e_k` measured at sample k is the consequence of :math:`u_{k-1}`, so

.. math::

    w \\leftarrow w + \\eta \\odot \\frac{e_k}{c_P}\\,s_k\\,
        \\frac{1}{u_{max}}\\frac{\\partial v_{k-1}}{\\partial w},

with :math:`s_k` the sign of the plant Jacobian :math:`\\partial y/\\partial u` and
:math:`\\partial v/\\partial w` the network's gradient at the previous sample (zero while the
output was saturated: Shu's output neuron, which also stops the weights winding up).
:math:`\\eta = (\\eta_h, \\eta_h, \\eta_h, \\eta_o, \\eta_o, \\eta_o)` (dimensionless) for the
hidden and output layers. The hidden neurons' derivatives are the activation's analytic
derivative (1 inside the linear range, 0 when saturated) instead of Shu's sign ratio
:math:`\\mathrm{sgn}(\\Delta q/\\Delta\\mathrm{net})`, which it equals in the linear range.

Jacobian sign, ``jacobian``:

``"fixed"``
    :math:`s = +1` from the actuator polarity (+V gives +angle; ``docs/algorithms.md`` 3.2).
``"estimated"``
    Cong & Liang: :math:`s_k = \\mathrm{sgn}\\big((y_k - y_{k-1})/(v_{k-1} - v_{k-2})\\big)`,
    holding the last sign when either difference is below ``jacobian_eps`` or the output was
    saturated.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from nnpid_cosim.errors import check_choice

from .actor import N_WEIGHTS
from .base import N_JOINTS
from .learning import LearningController

if TYPE_CHECKING:  # the laws import casadi (slow): imported when a law is built
    from .laws.base import JointLawSpec

__all__ = ["GradientNNPID", "JACOBIANS"]

#: accepted Jacobian-sign modes
JACOBIANS = ("fixed", "estimated")


class GradientNNPID(LearningController):
    """Gradient-trained NNPID (see the module docstring).

    Parameters
    ----------
    eta_out : float
        Learning rate of the output weights :math:`w^2` (dimensionless), >= 0.
    eta_hidden : float
        Learning rate of the hidden weights :math:`w^1` (dimensionless), >= 0.
    jacobian : {"fixed", "estimated"}
        Plant-Jacobian sign (see the module docstring).
    jacobian_eps : float
        Hold threshold of the estimated sign (rad for dy, V for dv).
    activation, init, ...
        Options of :class:`~nnpid_cosim.controllers.learning.LearningController`; the
        defaults here are ``activation="satlin"`` and ``init="pid"``.

    Attributes
    ----------
    weights, effective_gains
        Inspectable state.
    """

    def __init__(
        self,
        *,
        eta_out: float = 1e-3,
        eta_hidden: float = 1e-4,
        jacobian: str = "fixed",
        jacobian_eps: float = 1e-6,
        activation: str = "satlin",
        init: str = "pid",
        **kwargs,
    ) -> None:
        check_choice("jacobian", jacobian, JACOBIANS, quote=True)
        if not eta_out >= 0 or not eta_hidden >= 0:
            raise ValueError(f"learning rates must be >= 0, got {eta_out!r}, {eta_hidden!r}")
        self.eta_out, self.eta_hidden = float(eta_out), float(eta_hidden)
        self.jacobian, self.jacobian_eps = jacobian, float(jacobian_eps)
        super().__init__(activation=activation, init=init, **kwargs)

    def _initial_state(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        state = self._common_initial_state(rng)
        state["grad"] = np.zeros((N_JOINTS, N_WEIGHTS))
        state["jsign"] = np.ones(N_JOINTS)
        return state

    def law_spec(self) -> JointLawSpec:
        """The gradient NNPID law of this instance's settings, built by
        :func:`~nnpid_cosim.controllers.laws.learning_laws.gradient_nnpid_spec`.
        It is the one sample step that the compiled block, its accelerated form and its FMU
        run."""
        from .laws.learning_laws import gradient_nnpid_spec

        return gradient_nnpid_spec(self)

    def _common_initial_state(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        state = super()._common_initial_state(rng)
        state["v2"] = np.zeros(N_JOINTS)
        return state
