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


def _phi(name: str, x: np.ndarray) -> np.ndarray:
    if name == "bipolar":
        return np.tanh(0.5 * x)
    if name == "logistic":
        return 0.5 * (1.0 + np.tanh(0.5 * x))
    return np.clip(x, -1.0, 1.0)


def _dphi(name: str, x: np.ndarray) -> np.ndarray:
    if name == "bipolar":
        t = np.tanh(0.5 * x)
        return 0.5 * (1.0 - t * t)
    if name == "logistic":
        t = np.tanh(0.5 * x)
        return 0.25 * (1.0 - t * t)
    return (np.abs(x) < 1.0).astype(float)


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

    @property
    def slope0(self) -> float:
        """:math:`\\phi'(0)` of the activation."""
        return {"bipolar": 0.5, "logistic": 0.25, "satlin": 1.0}[self.activation]

    def phi(self, pre: np.ndarray) -> np.ndarray:
        """Hidden activation :math:`\\phi` applied elementwise."""
        return _phi(self.activation, pre)

    def dphi(self, pre: np.ndarray) -> np.ndarray:
        """Derivative :math:`\\phi'` applied elementwise."""
        return _dphi(self.activation, pre)

    def normalise(self, rho: np.ndarray) -> np.ndarray:
        """Network inputs :math:`\\rho_j / c_j` (dimensionless), shape of ``rho``."""
        return rho * self._inv_scales

    def preactivations(self, w: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Hidden pre-activations :math:`w^1_j x_j` for normalised inputs ``x``.

        ``w`` has shape (..., 6); ``x`` (J, 3) broadcasts against ``w[..., :3]`` -- for a
        stack of points ``w`` (J, m, 6) pass ``x[:, None, :]``.
        """
        return w[..., :3] * x

    def command(self, w: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Saturated and unsaturated command for normalised inputs ``x``.

        Parameters
        ----------
        w : numpy.ndarray, shape (..., 6)
            Weights.
        x : numpy.ndarray
            Normalised regressors broadcastable to ``w[..., :3]``.

        Returns
        -------
        u, v : numpy.ndarray, shape ``w.shape[:-1]``
            Command (V) saturated to +-u_max, and before saturation.
        """
        u, v, _ = self.evaluate(w, x)
        return u, v

    def evaluate(
        self, w: np.ndarray, x: np.ndarray, a2: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`command` with the pre-activations, and an optional I memory ``a2``.

        ``a2`` (broadcastable to ``w[..., 1]``) is added to the I pre-activation (the
        literal recurrence of NNPID-AC's ``integral="recurrence"``).

        Returns
        -------
        u, v : numpy.ndarray
            Saturated and raw command (V).
        pre : numpy.ndarray, shape of ``w[..., :3] * x``
            Pre-activations :math:`w^1_j x_j` (+ ``a2`` for the I neuron).
        """
        pre = w[..., :3] * x
        if a2 is not None:
            pre[..., 1] += a2
        v = self.u_max * np.einsum("...j,...j->...", w[..., 3:], _phi(self.activation, pre))
        return np.clip(v, -self.u_max, self.u_max), v, pre

    def gradient(self, w: np.ndarray, x: np.ndarray) -> np.ndarray:
        """:math:`\\partial v/\\partial w` (V per unit weight), shape (..., 6)."""
        pre = w[..., :3] * x
        hidden = _phi(self.activation, pre)
        dh = _dphi(self.activation, pre)
        g1 = self.u_max * w[..., 3:] * dh * x
        g2 = self.u_max * hidden
        return np.concatenate([g1, np.broadcast_to(g2, g1.shape)], axis=-1)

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
