"""Discrete PID per joint (the paper's baseline) and the SIMC tuning of ``pid-tuned``.

The paper gives Kp = 25, Ki = 1.5, Kd = -1.0 without units or discretisation. This module
reads them in the **parallel form with the I and D terms scaled by Ts**, error in rad and
command in V:

.. math::

    u_k = \\mathrm{sat}_{\\pm u_{max}}\\Big(K_p e_k + K_i\\,T_s\\sum_{j\\le k} e_j
          + K_d\\,\\frac{e_k - e_{k-1}}{T_s}\\Big),\\qquad e_k = r_k - y_k,

so Kp is in V/rad, Ki in V/(rad s) and Kd in V s/rad. (On the benchmark arm this reading is
stable; the per-sample reading without Ts, Ki sum(e) + Kd (e_k - e_{k-1}), is not.)
The integral sum is the regressor :math:`z_k` of :mod:`~nnpid_cosim.controllers.regressors`:
clipped to ``+-z_max`` and frozen by conditional integration while the command is saturated
and the error would drive it further (anti-windup). The first sample has no derivative kick.

``pid-tuned`` uses :func:`simc_pid_gains`: Skogestad's SIMC rules (J. Process Control 13,
2003) for the per-joint linear model :math:`G(s) = k/(s(\\tau s + 1))` (rad/V), which is the
model of :func:`nnpid_cosim.plants.linear.joint_transfer_function` without inductance, with
the sample-and-hold delay :math:`\\theta = T_s/2` as the effective dead time. See the function
for the formulas; the gains used by the registry are stored in
:mod:`nnpid_cosim.controllers.settings`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .base import DEFAULT_TS, DEFAULT_U_MAX, N_JOINTS, JointController
from .regressors import RegressorSettings, initial_memory

if TYPE_CHECKING:  # the laws import casadi (slow): imported when a law is built
    from .laws.base import JointLawSpec

__all__ = ["PID", "PAPER_GAINS", "simc_pid_gains"]

#: the paper's gains (Kp V/rad, Ki V/(rad s), Kd V s/rad) in the reading above
PAPER_GAINS = (25.0, 1.5, -1.0)


def _per_joint(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape not in ((), (N_JOINTS,)):
        raise ValueError(f"{name} must be a scalar or {N_JOINTS} per-joint values, got {value!r}")
    arr = np.broadcast_to(arr, (N_JOINTS,)).copy()
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def simc_pid_gains(
    k: float, tau: float, tau_c: float, theta: float = DEFAULT_TS / 2
) -> tuple[float, float, float]:
    """SIMC PID gains for an integrating process with lag, in the parallel form.

    For :math:`G(s) = k e^{-\\theta s} / (s(\\tau s + 1))` the SIMC rules give the series
    (cascade) PID :math:`K_c (1 + 1/(\\tau_I s))(1 + \\tau_D s)` with

    .. math::

        K_c = \\frac{1}{k(\\tau_c + \\theta)},\\qquad \\tau_I = 4(\\tau_c + \\theta),\\qquad
        \\tau_D = \\tau,

    converted to the parallel form :math:`K_p = K_c(1 + \\tau_D/\\tau_I)`,
    :math:`K_i = K_c/\\tau_I`, :math:`K_d = K_c\\tau_D`.

    Parameters
    ----------
    k : float
        Velocity gain (rad/s per V), > 0.
    tau : float
        Mechanical time constant (s), >= 0.
    tau_c : float
        Desired closed-loop time constant (s), > 0: the one tuning knob.
    theta : float
        Effective dead time (s), >= 0; default Ts/2 for the zero-order hold at Ts = 1 ms.

    Returns
    -------
    (Kp, Ki, Kd) : tuple of float
        In V/rad, V/(rad s), V s/rad.
    """
    if not k > 0 or not tau >= 0 or not tau_c > 0 or not theta >= 0:
        raise ValueError(
            f"need k > 0 rad/(s V), tau >= 0 s, tau_c > 0 s, theta >= 0 s; got k={k!r}, "
            f"tau={tau!r}, tau_c={tau_c!r}, theta={theta!r}"
        )
    kc = 1.0 / (k * (tau_c + theta))
    tau_i = 4.0 * (tau_c + theta)
    return kc * (1.0 + tau / tau_i), kc / tau_i, kc * tau


class PID(JointController):
    """Discrete parallel PID, one per joint, as a block (see the module docstring).

    Parameters
    ----------
    kp, ki, kd : float or array (4,)
        Gains per joint: V/rad, V/(rad s), V s/rad. Default: the paper's 25, 1.5, -1.0.
    ts : float
        Control period (s). Default 1e-3.
    u_max : float
        Command saturation (V). Default 5.
    z_max : float
        Clip of the integral state sum(e) Ts (rad s). Default 1.
    anti_windup : bool
        Conditional integration while saturated. Default True.
    derivative : {"error", "measurement"}
        Differentiate e (default) or -y.
    derivative_filter : float
        Derivative filter time constant (s); 0 (default) = none.
    seed : int or None
        Unused (the PID is deterministic); accepted for a uniform interface.
    backend : {"compiled", "casadi"}
        Compiled CasADi law (default), the same in CasADi's virtual machine, or the numpy
        reference (:class:`~nnpid_cosim.controllers.base.JointController`).

    Attributes
    ----------
    gains : numpy.ndarray, shape (4, 3)
        [Kp, Ki, Kd] per joint.
    state : dict
        Regressor memories (``z`` is the integral state, rad s).
    """

    def __init__(
        self,
        kp: ArrayLike = PAPER_GAINS[0],
        ki: ArrayLike = PAPER_GAINS[1],
        kd: ArrayLike = PAPER_GAINS[2],
        *,
        ts: float = DEFAULT_TS,
        u_max: float = DEFAULT_U_MAX,
        z_max: float = 1.0,
        anti_windup: bool = True,
        derivative: str = "error",
        derivative_filter: float = 0.0,
        seed: int | str | None = None,
        backend: str = "compiled",
    ) -> None:
        self.gains = np.stack(
            [_per_joint(kp, "kp"), _per_joint(ki, "ki"), _per_joint(kd, "kd")], axis=-1
        )
        self.regressor_settings = RegressorSettings(
            ts=ts,
            u_max=u_max,
            z_max=z_max,
            anti_windup=anti_windup,
            derivative=derivative,
            derivative_filter=derivative_filter,
        )
        super().__init__(ts=ts, u_max=u_max, seed=seed, backend=backend)

    @property
    def effective_gains(self) -> np.ndarray:
        """[Kp, Ki, Kd] per joint (4, 3), in V/rad, V/(rad s), V s/rad."""
        return self.gains.copy()

    def _initial_state(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        return initial_memory(N_JOINTS)

    def law_spec(self) -> JointLawSpec:
        """The PID law of this instance's settings, built by
        :func:`~nnpid_cosim.controllers.laws.pid_law.pid_spec`.
        It is the one sample step that the compiled block, its accelerated form and its FMU
        run."""
        from .laws.pid_law import pid_spec

        return pid_spec(self)
