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

import numpy as np

from nnpid_cosim.errors import check_choice

from .actor import DEFAULT_SCALES, N_WEIGHTS, PIDActor
from .base import DEFAULT_TS, DEFAULT_U_MAX, N_JOINTS, JointController
from .pid import PAPER_GAINS
from .regressors import RegressorSettings, initial_memory
from .sensitivity import SensitivitySettings, initial_sensitivity_memory

__all__ = ["LearningController", "FilteredLearningController", "INITS"]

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
        keep the effective derivative gain >= 0 (``docs/algorithms.md`` 4.5, remedy 6: the learning
        loop otherwise drives Kd towards -1/c, cancelling the motor's back-EMF damping).
    ts, u_max, seed, backend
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
        seed: int | str | None = None,
        backend: str = "compiled",
    ) -> None:
        check_choice("init", init, INITS, quote=True)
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
        super().__init__(ts=ts, u_max=u_max, seed=seed, backend=backend)

    #: Watched by every diagram for diverging weights (:mod:`nnpid_cosim.diagram.watch`).
    learning_block = True

    @property
    def random_block(self) -> bool:
        """Whether the initial weights are drawn from :attr:`seed` (``init="random"``)."""
        return self.init == "random"

    # -- the initial state -----------------------------------------------------------------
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


class FilteredLearningController(LearningController):
    """Base of the learners whose weights a square-root cubature Kalman filter estimates
    (HybridCKFNNPID and NNPIDAC): the filter's state and its inspection.

    State added to :class:`LearningController`'s: ``S`` (4, 6, 6), the lower Cholesky factor
    of each joint's weight covariance, starting at :math:`\\sqrt{p_0} I`; the counters
    ``guard_events`` and ``downdate_failures`` (4,). Subclasses set ``p0``.
    """

    p0: float

    def _filter_initial_state(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        state = self._common_initial_state(rng)
        state["S"] = np.broadcast_to(np.sqrt(self.p0) * np.eye(N_WEIGHTS), (N_JOINTS, 6, 6)).copy()
        state["guard_events"] = np.zeros(N_JOINTS)
        state["downdate_failures"] = np.zeros(N_JOINTS)
        return state

    @property
    def covariance(self) -> np.ndarray:
        """Weight covariances :math:`S S^T` per joint, (4, 6, 6)."""
        s = self.state["S"]
        return s @ np.swapaxes(s, -1, -2)

    @property
    def guard_events(self) -> np.ndarray:
        """Number of guard firings per joint."""
        return self.state["guard_events"].astype(int)

    @property
    def downdate_failures(self) -> np.ndarray:
        """Number of failed downdates (prior kept) per joint."""
        return self.state["downdate_failures"].astype(int)
