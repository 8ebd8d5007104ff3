"""Common base of the learning controllers: the actor, its regressors and its weights.

:class:`LearningController` holds one :class:`~nnpid_cosim.controllers.actor.PIDActor` and
six weights per joint, the PID regressors with anti-windup, the plant-sensitivity estimate,
and the weight initialisation:

``init="random"``
    :math:`w_0 \\sim N(0, \\sigma_0^2 I)`, drawn from ``numpy.random.default_rng(seed)``
    (the paper: "the initial weights ... are initiated by random").
``init="pid"``
    the weights that realise the gains ``init_gains`` (default the paper's PID, Kp 25,
    Ki 1.5, Kd -1.0) at zero input (:meth:`PIDActor.pid_weights`): a warm start.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .actor import DEFAULT_SCALES, N_WEIGHTS, PIDActor
from .base import DEFAULT_TS, DEFAULT_U_MAX, N_JOINTS, JointController
from .pid import PAPER_GAINS
from .regressors import RegressorSettings, initial_memory
from .sensitivity import SensitivitySettings, initial_sensitivity_memory

__all__ = ["LearningController", "INITS"]

#: accepted weight initialisations
INITS = ("random", "pid")


class LearningController(JointController):
    """Base of GradientNNPID, HybridCKFNNPID and NNPIDAC (see the module docstring).

    Parameters
    ----------
    activation : {"bipolar", "logistic", "satlin"}
        Hidden activation of the actor.
    scales : tuple of 3 floats
        Regressor scales c_P (rad), c_I (rad s), c_D (rad/s).
    init : {"random", "pid"}
        Weight initialisation.
    init_std : float
        Standard deviation sigma_0 of random initial weights (dimensionless).
    init_gains : tuple of 3 floats
        Gains (V/rad, V/(rad s), V s/rad) of the PID warm start.
    z_max : float
        Clip of the integral regressor (rad s).
    anti_windup : bool
        Conditional integration while saturated.
    derivative : {"error", "measurement"}
        D regressor from e or from -y.
    derivative_filter : float
        Derivative filter time constant (s), 0 = none.
    sensitivity : SensitivitySettings or None
        Plant-sensitivity estimator settings (default :class:`SensitivitySettings()`).
    kd_projection : bool
        After every weight update set :math:`w^1_3 = 0` where :math:`w^1_3 w^2_3 < 0`, i.e.
        keep the effective derivative gain >= 0 (``algorithms.md`` 4.5, remedy 6: the learning
        loop otherwise drives Kd towards -1/c, cancelling the motor's back-EMF damping).
    ts, u_max, seed
        As in :class:`~nnpid_cosim.controllers.base.JointController`.
    """

    def __init__(
        self,
        *,
        activation: str = "bipolar",
        scales: tuple[float, float, float] = DEFAULT_SCALES,
        init: str = "random",
        init_std: float = 1.0,
        init_gains: tuple[float, float, float] = PAPER_GAINS,
        z_max: float = 1.0,
        anti_windup: bool = True,
        derivative: str = "error",
        derivative_filter: float = 0.0,
        sensitivity: SensitivitySettings | None = None,
        kd_projection: bool = False,
        ts: float = DEFAULT_TS,
        u_max: float = DEFAULT_U_MAX,
        seed: int | None = None,
    ) -> None:
        if init not in INITS:
            raise ValueError(f"unknown init {init!r}; accepted: " + ", ".join(map(repr, INITS)))
        if not init_std > 0:
            raise ValueError(f"init_std must be > 0, got {init_std!r}")
        self.actor = PIDActor(activation=activation, scales=tuple(scales), u_max=u_max)
        self.init = init
        self.init_std = float(init_std)
        self.init_gains = tuple(float(g) for g in init_gains)
        self.regressor_settings = RegressorSettings(
            ts=ts,
            u_max=u_max,
            z_max=z_max,
            anti_windup=anti_windup,
            derivative=derivative,
            derivative_filter=derivative_filter,
        )
        self.sensitivity_settings = SensitivitySettings() if sensitivity is None else sensitivity
        self.kd_projection = bool(kd_projection)
        super().__init__(ts=ts, u_max=u_max, seed=seed)
        self._inv_scales = 1.0 / np.asarray(self.actor.scales, dtype=float)
        self._u_max3 = np.full(3, self.u_max)

    def initial_weights(self, rng: np.random.Generator) -> np.ndarray:
        """Initial weights (4, 6) per ``init``."""
        if self.init == "pid":
            return self.actor.pid_weights(*self.init_gains, n_joints=N_JOINTS)
        return self.init_std * rng.standard_normal((N_JOINTS, N_WEIGHTS))

    def _common_initial_state(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        state = initial_memory(N_JOINTS)
        state.update(initial_sensitivity_memory(N_JOINTS, self.sensitivity_settings))
        state["w"] = self.initial_weights(rng)
        return state

    @staticmethod
    def _store_history(new: dict, state: Mapping, y: np.ndarray, u: np.ndarray, g) -> None:
        """Shift the sensitivity estimator's histories (keys g, y1, y2, u1, u2, n_samples)."""
        new["g"] = g
        new["y2"] = state["y1"]
        new["y1"] = new["y_prev"]
        new["u2"] = state["u1"]
        new["u1"] = u
        new["n_samples"] = state["n_samples"] + 1.0

    def _project(self, w: np.ndarray) -> np.ndarray:
        """Apply the Kd >= 0 projection if enabled (``w`` is a fresh array, changed in place)."""
        if self.kd_projection:
            neg = w[:, 2] * w[:, 5] < 0.0
            if neg.any():
                w[neg, 2] = 0.0
        return w

    # -- vectorised actor evaluation (hot path) --------------------------------------------
    @staticmethod
    def _points(w: np.ndarray, s: np.ndarray, xi_t: np.ndarray) -> np.ndarray:
        """Cubature points :math:`w + S\\xi_i` in the layout (J, 6, m), from ``xi_t`` (6, m).

        Weights along the middle axis and points along the last keep every later operation
        on contiguous (J, 3, m) blocks.
        """
        n = w.shape[-1]
        return (s.reshape(-1, n) @ xi_t).reshape(w.shape[0], n, -1) + w[:, :, None]

    def _points_command(self, pts: np.ndarray, x: np.ndarray, a2) -> np.ndarray:
        """Saturated actor command (J, m) at weight points ``pts`` (J, 6, m)."""
        if a2 is None and self.actor.activation == "bipolar":  # tanh(pre / 2) in one pass
            hidden = np.tanh(pts[:, :3, :] * (0.5 * x)[:, :, None])
        else:
            pre = pts[:, :3, :] * x[:, :, None]
            if a2 is not None:
                pre[:, 1, :] += a2[:, None]
            hidden = self.actor.phi(pre)
        p = pts[:, 3:, :] * hidden
        v = (p[:, 0] + p[:, 1] + p[:, 2]) * self.u_max
        return np.minimum(np.maximum(v, -self.u_max), self.u_max)

    def _mean_command(self, w: np.ndarray, x: np.ndarray, a2):
        """Saturated and raw command (J,) and pre-activations (J, 3) at weights (J, 6)."""
        pre = w[:, :3] * x
        if a2 is not None:
            pre[:, 1] += a2
        v = (w[:, 3:] * self.actor.phi(pre)) @ self._u_max3
        return np.minimum(np.maximum(v, -self.u_max), self.u_max), v, pre

    # -- inspection ------------------------------------------------------------------------
    @property
    def weights(self) -> np.ndarray:
        """Current weights (4, 6): [w1_P, w1_I, w1_D, w2_P, w2_I, w2_D] per joint."""
        return self.state["w"].copy()

    @property
    def effective_gains(self) -> np.ndarray:
        """Small-signal [Kp, Ki, Kd] per joint (4, 3): V/rad, V/(rad s), V s/rad."""
        return self.actor.effective_gains(self.state["w"])

    @property
    def sensitivity(self) -> np.ndarray:
        """Plant-sensitivity estimate g per joint (rad/V)."""
        return self.state["g"].copy()
