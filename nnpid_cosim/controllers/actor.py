"""The PID-like neural network (the actor), shared by the three learning controllers.

Per joint, six weights :math:`w = [w^1_1, w^1_2, w^1_3, w^2_1, w^2_2, w^2_3]`
(``docs/algorithms.md`` 3 and 4.1, the paper's Eq. 4 with the corrected memory index):

.. math::

    v = u_{n}\\sum_{j=1}^{3} w^2_j\\,\\phi\\big(w^1_j\\,\\rho_j / c_j\\big),\\qquad
    u = \\mathrm{sat}_{\\pm u_{max}}(v),

with the regressors :math:`\\rho = [e_k, z_k, d_k]` of
:mod:`~nnpid_cosim.controllers.regressors` (rad, rad s, rad/s), fixed regressor scales
:math:`c = (c_P, c_I, c_D)` (same units) that make the network inputs O(1) and the output
scale :math:`u_n = u_{max}` (V), so all weights are dimensionless. The P neuron sees the error,
the I neuron the accumulated error (:math:`w^1_2 z_k`, the weight outside the sum:
``docs/algorithms.md`` 4.1 / pitfall 8), the D neuron the error difference. For constant weights
this is Eq. 4 with :math:`b_k = [0, q_{2,k-1}, -q_{3,k-1}]`.

Hidden activations :math:`\\phi`:

``"bipolar"``
    :math:`2\\sigma(x) - 1 = \\tanh(x/2)`, zero-centred (the recommended reading, pitfall 4).
``"logistic"``
    :math:`\\sigma(x) = 1/(1 + e^{-x})`, the paper-literal choice (output 1/2 at zero input).
``"satlin"``
    :math:`\\mathrm{clip}(x, -1, 1)`, Shu's PIDNN neurons (Cong & Liang's NNPID).

The effective PID gains at zero input are
:math:`K_j = u_n w^2_j w^1_j \\phi'(0) / c_j` (V/rad, V/(rad s), V s/rad), and
:meth:`PIDActor.pid_weights` returns the weights that realise given gains:
:math:`w^1_j = 1/\\phi'(0)`, :math:`w^2_j = K_j c_j / u_n`. With ``"satlin"`` the untrained
network then **equals** the discrete PID of :mod:`~nnpid_cosim.controllers.pid` sample by sample
whenever no hidden neuron saturates, and also whenever a saturated P neuron only occurs
while the command is saturated anyway (with the default scales, on the benchmark).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from nnpid_cosim.errors import check_choice

__all__ = ["PIDActor", "ACTIVATIONS", "DEFAULT_SCALES", "N_WEIGHTS"]

#: number of weights per joint
N_WEIGHTS = 6
#: default regressor scales c_P (rad), c_I (rad s), c_D (rad/s)
DEFAULT_SCALES = (1.0, 1.0, 5.0)
#: activation name -> (phi, phi', phi'(0))
ACTIVATIONS = ("bipolar", "logistic", "satlin")


@dataclass(frozen=True)
class PIDActor:
    """The PID-like network of the module docstring (stateless; weights are arguments).

    Parameters
    ----------
    activation : {"bipolar", "logistic", "satlin"}
        Hidden activation.
    scales : tuple of 3 floats
        Regressor scales c_P (rad), c_I (rad s), c_D (rad/s), all > 0.
    u_max : float
        Output scale u_n and saturation (V).
    """

    activation: str = "bipolar"
    scales: tuple[float, float, float] = DEFAULT_SCALES
    u_max: float = 5.0

    def __post_init__(self) -> None:
        check_choice("activation", self.activation, ACTIVATIONS, quote=True)
        sc = np.asarray(self.scales, dtype=float)
        if sc.shape != (3,) or not np.all(sc > 0) or not np.all(np.isfinite(sc)):
            raise ValueError(
                f"scales must be 3 positive numbers (rad, rad s, rad/s): {self.scales}"
            )
        if not self.u_max > 0:
            raise ValueError(f"u_max must be > 0 V, got {self.u_max!r}")
        object.__setattr__(self, "_inv_scales", 1.0 / sc)

    def __getattr__(self, name: str):
        """A removed numpy method names where it went (:mod:`~nnpid_cosim.controllers.removed`)."""
        from .removed import removed

        raise removed("PIDActor", name)

    @property
    def slope0(self) -> float:
        """:math:`\\phi'(0)` of the activation."""
        return {"bipolar": 0.5, "logistic": 0.25, "satlin": 1.0}[self.activation]

    def pid_weights(
        self, kp: ArrayLike, ki: ArrayLike, kd: ArrayLike, n_joints: int = 4
    ) -> np.ndarray:
        """Weights (n_joints, 6) realising gains Kp, Ki, Kd (V/rad, V/(rad s), V s/rad)."""
        k = np.stack(
            [np.broadcast_to(np.asarray(g, dtype=float), (n_joints,)) for g in (kp, ki, kd)],
            axis=-1,
        )
        w1 = np.full((n_joints, 3), 1.0 / self.slope0)
        w2 = k * np.asarray(self.scales) / self.u_max
        return np.concatenate([w1, w2], axis=-1)

    def effective_gains(self, w: np.ndarray) -> np.ndarray:
        """Small-signal gains [Kp, Ki, Kd] (V/rad, V/(rad s), V s/rad) at zero input, (..., 3)."""
        return self.u_max * w[..., 3:] * w[..., :3] * self.slope0 * self._inv_scales
