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
from .regressors import _ONE, RegressorSettings, initial_memory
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
        self._setup_constants()

    def _setup_constants(self) -> None:
        """Constants of the hot path, precomputed once (read-only arrays).

        Per-joint constants are (J,) arrays and the others 0-d arrays: numpy's ufuncs take
        either faster than a Python float, which has to be converted at every call.
        """
        rs, ss = self.regressor_settings, self.sensitivity_settings

        def full(value):
            arr = np.full(N_JOINTS, float(value))
            arr.setflags(write=False)
            return arr

        self._k_ts = full(rs.ts)
        self._k_inv_ts = full(1.0 / rs.ts)
        self._k_zmax, self._k_mzmax = full(rs.z_max), full(-rs.z_max)
        self._k_umax, self._k_mumax = full(self.u_max), full(-self.u_max)
        self._k_umax0, self._k_mumax0 = np.array(self.u_max), np.array(-self.u_max)
        self._k_two, self._k_mu, self._k_lam = full(2.0), full(ss.mu), full(ss.lam)
        #: rho -> actor inputs x, and -> x/2 (the argument of tanh for "bipolar")
        self._half_inv_scales = 0.5 * self._inv_scales
        self._bipolar = self.actor.activation == "bipolar"
        self._polarity = 1.0 if ss.g0 > 0 else -1.0

    # -- fast shared steps (same arithmetic as pid_regressors / update_sensitivity) ---------
    def _regressors(self, state: Mapping[str, np.ndarray], r: np.ndarray, y: np.ndarray):
        """:func:`~nnpid_cosim.controllers.regressors.pid_regressors` for the learners.

        Returns ``rho`` as a (3, J) array (rows e, z, d) and the new memories; the
        anti-windup sign is that of the integral gain :math:`w^1_2 w^2_2`. Same operations
        in the same order, with fewer numpy calls (scalar tests in Python).
        """
        rs = self.regressor_settings
        e = r - y
        z_prev = state["z"]
        z_new = np.minimum(np.maximum(z_prev + self._k_ts * e, self._k_mzmax), self._k_zmax)
        if rs.anti_windup:
            v_prev = state["v_prev"]
            u_max = self.u_max
            if any(abs(v) > u_max for v in v_prev.tolist()):
                w = state["w"]
                hold = (np.abs(v_prev) > u_max) & ((w[:, 1] * w[:, 4]) * e * v_prev > 0.0)
                z_new = np.where(hold, z_prev, z_new)
        if state["started"][0] > 0.0:
            raw = (e - state["e_prev"]) if rs.derivative == "error" else (state["y_prev"] - y)
            tf = rs.derivative_filter
            if tf == 0.0:
                d_new = raw * self._k_inv_ts
            else:
                d_new = (tf * state["d"] + raw) * (1.0 / (tf + rs.ts))
        else:  # bumpless start: e_{-1} := e_0, y_{-1} := y_0
            d_new = np.zeros(N_JOINTS)
        rho = np.array((e, z_new, d_new))
        new = {
            "e_prev": e,
            "y_prev": y.copy(),
            "z": z_new,
            "d": d_new,
            "v_prev": state["v_prev"],
            "started": _ONE,
        }
        return rho, new

    def _sensitivity(self, y: np.ndarray, state: Mapping[str, np.ndarray]) -> np.ndarray:
        """:func:`~nnpid_cosim.controllers.sensitivity.update_sensitivity`, fewer numpy calls."""
        ss = self.sensitivity_settings
        g = state["g"]
        if ss.mode == "fixed" or state["n_samples"][0] < 2:
            return g
        u1, u2 = state["u1"], state["u2"]
        du = u1 - u2
        d2y = y - self._k_two * state["y1"] + state["y2"]
        g_new = g + (self._k_mu * du) * (d2y - g * du) / (self._k_lam + du * du)
        u_max = self.u_max
        if any(abs(v) >= u_max for v in u1.tolist() + u2.tolist()):  # hold while saturated
            held = (np.abs(u1) >= u_max) | (np.abs(u2) >= u_max)
            g_new = np.where(held, g, g_new)
        g_min = ss.g_min
        signed = (g_new * self._polarity).tolist()
        # reset on a sign flip or a small magnitude (skipped, as there, if a value is NaN)
        if any(v < g_min or v <= 0.0 for v in signed) and not any(v != v for v in signed):
            sg = g_new * self._polarity
            g_new = np.where((sg < g_min) | (sg <= 0.0), ss.g0, g_new)
        return g_new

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
            prod = w[:, 2] * w[:, 5]
            if any(v < 0.0 for v in prod.tolist()):
                w[prod < 0.0, 2] = 0.0
        return w

    # -- vectorised actor evaluation (hot path) --------------------------------------------
    def _actor_inputs_fast(self, rho: np.ndarray, state: Mapping[str, np.ndarray], recurrence):
        """Actor inputs (J, 3) from ``rho`` (3, J) and the I memory (recurrence) or None.

        For the bipolar activation without the recurrence the inputs are returned halved,
        :math:`x/2`, the argument scale of :math:`\\tanh` (:meth:`_points_command` and
        :meth:`_mean_command` then skip the factor 1/2: the same numbers, as halving is
        exact).
        """
        if recurrence:
            x = rho.T * self._inv_scales
            x[:, 1] = (rho[1] - state["z"]) * self._inv_scales[1]
            return x, state["a2"]
        if self._bipolar:
            return rho.T * self._half_inv_scales, None
        return rho.T * self._inv_scales, None

    def _points_command(self, w: np.ndarray, s: np.ndarray, x: np.ndarray, a2) -> np.ndarray:
        """Saturated actor command (J, m) at the cubature points :math:`w + S\\xi_i`.

        The points are formed in the layout (J, 6, m) by one product
        :math:`[S,\\ w]\\,[\\xi^T; 1]` (``self._xi_aug``, (7, m)); weights along the middle
        axis and points along the last keep every later operation on contiguous blocks.
        ``x`` and ``a2`` as returned by :meth:`_actor_inputs_fast`.
        """
        j, n = w.shape
        aug = np.concatenate((s, w[:, :, None]), axis=2).reshape(j * n, n + 1)
        pts = (aug @ self._xi_aug).reshape(j, n, -1)
        if a2 is None and self._bipolar:  # x is already halved: tanh(pre / 2)
            hidden = np.tanh(pts[:, :3, :] * x[:, :, None])
        else:
            pre = pts[:, :3, :] * x[:, :, None]
            if a2 is not None:
                pre[:, 1, :] += a2[:, None]
            hidden = self.actor.phi(pre)
        v = self._u_max3 @ (pts[:, 3:, :] * hidden)
        return np.minimum(np.maximum(v, self._k_mumax0), self._k_umax0)

    def _mean_command(self, w: np.ndarray, x: np.ndarray, a2):
        """Saturated and raw command (J,) and pre-activations (J, 3) at weights (J, 6).

        ``x`` and ``a2`` as returned by :meth:`_actor_inputs_fast` (the pre-activations are
        returned only with ``a2``, else None).
        """
        if a2 is None and self._bipolar:
            v = (w[:, 3:] * np.tanh(w[:, :3] * x)) @ self._u_max3
            pre = None
        else:
            pre = w[:, :3] * x
            if a2 is not None:
                pre[:, 1] += a2
            v = (w[:, 3:] * self.actor.phi(pre)) @ self._u_max3
        return np.minimum(np.maximum(v, self._k_mumax), self._k_umax), v, pre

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
