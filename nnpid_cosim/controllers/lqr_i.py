"""LQR with integral action on the arm linearised at q_ref, a MIMO baseline.

Design (:func:`lqr_i_design`). The quasi-static arm (states q, qd; the inductance is
neglected, L/R = 0.42 us) is linearised exactly at the operating pose :math:`q_{op}`
(default ``Q_REF``) with the holding command :math:`u_{op}` of that pose
(:func:`nnpid_cosim.plants.linear.linearize`), discretised with a zero-order hold at
:math:`T_s` to :math:`(A_d, B_d)`, and augmented with the integral of the angle error,
:math:`z_{k+1} = z_k + T_s(q_k - r_k)`:

.. math::

    A_a = \\begin{bmatrix} A_d & 0 \\\\ T_s [I\\ 0] & I \\end{bmatrix},\\qquad
    B_a = \\begin{bmatrix} B_d \\\\ 0 \\end{bmatrix},\\qquad
    K = \\mathrm{dlqr}(A_a, B_a, Q, R)\\quad(\\texttt{control.dlqr}),

with Bryson's weights :math:`Q = \\mathrm{diag}(1/e_{max}^2\\,I, 1/\\dot q_{max}^2\\,I,
1/z_{max}^2\\,I)`, :math:`R = I/u_{max}^2`.

Law (:func:`~nnpid_cosim.controllers.laws.baseline_laws.lqr_i_spec`). With the measured
angles :math:`y` and the filtered-difference velocity estimate :math:`\\hat{\\dot q}`
(:func:`~nnpid_cosim.controllers.laws.arm_base.velocity_estimate`; the design treats it as
the velocity: no observer),

.. math::

    v_k = u_{op} - K_q (y_k - r_k) - K_{\\dot q}\\hat{\\dot q}_k - K_z z_k,\\qquad
    u_k = \\mathrm{sat}_{\\pm u_{max}}(v_k),

and the integrator is updated by conditional integration (anti-windup): :math:`z_j` is
frozen while :math:`|v_j| > u_{max}` and the update would push :math:`v_j` further into the
limit (:math:`-K_{z,jj}\\,T_s(y_j - r_j)\\,v_j > 0`). The gains are those of the operating
pose whatever the reference (a gain-scheduled design is not attempted), and the model is the
nominal arm (no payload) on every task.
"""

from __future__ import annotations

import numpy as np

from nnpid_cosim.plants.arm import shared_model
from nnpid_cosim.plants.parameters import Q_REF, ArmParameters

from .arm_controller import DEFAULT_VELOCITY_FILTER, ArmController
from .base import DEFAULT_TS, DEFAULT_U_MAX, N_JOINTS

__all__ = ["LQRI", "lqr_i_design", "lqr_i_matrices"]


def _positive(value: float, name: str, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a number > 0 {unit}, got {value!r}")
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be > 0 {unit}, got {value!r}")
    return float(value)


def lqr_i_matrices(
    model: ArmParameters, q_op: np.ndarray, ts: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A_a, B_a, u_op)``: the augmented discrete model of the module docstring."""
    import control  # python-control only where an LQR-I is designed (a fast start elsewhere)

    from nnpid_cosim.plants.linear import linearize

    lin = linearize(model, q_op, model="quasi-static")
    a = np.asarray(lin.A)
    b = np.asarray(lin.B)[:, :N_JOINTS]
    n = a.shape[0]
    disc = control.c2d(control.ss(a, b, np.eye(n), np.zeros((n, N_JOINTS))), ts, method="zoh")
    a_a = np.zeros((n + N_JOINTS, n + N_JOINTS))
    a_a[:n, :n] = disc.A
    a_a[n:, :N_JOINTS] = ts * np.eye(N_JOINTS)
    a_a[n:, n:] = np.eye(N_JOINTS)
    b_a = np.vstack([np.asarray(disc.B), np.zeros((N_JOINTS, N_JOINTS))])
    return a_a, b_a, shared_model().holding_command(q_op, model)


def lqr_i_design(
    model: ArmParameters,
    q_op: np.ndarray,
    ts: float,
    angle_tolerance: float,
    velocity_tolerance: float,
    integral_tolerance: float,
    u_max: float,
) -> tuple[np.ndarray, np.ndarray]:
    """``(K, u_op)``: the gain (4, 12) on ``[q - r, qd, z]`` and the holding command (V).

    Bryson's weights from the tolerances: ``angle_tolerance`` (rad), ``velocity_tolerance``
    (rad/s), ``integral_tolerance`` (rad s) and ``u_max`` (V); ``control.dlqr`` on
    :func:`lqr_i_matrices`.
    """
    import control

    a_a, b_a, u_op = lqr_i_matrices(model, q_op, ts)
    weights = np.repeat(
        [1 / angle_tolerance**2, 1 / velocity_tolerance**2, 1 / integral_tolerance**2], N_JOINTS
    )
    gain, _, _ = control.dlqr(a_a, b_a, np.diag(weights), np.eye(N_JOINTS) / u_max**2)
    return np.asarray(gain), np.asarray(u_op, dtype=float)


class LQRI(ArmController):
    """LQR with integral action (see the module docstring).

    Parameters
    ----------
    angle_tolerance : float
        Bryson's largest acceptable angle error e_max (rad), > 0. Default 5 deg.
    velocity_tolerance : float
        Bryson's largest acceptable joint speed (rad/s), > 0. Default 3.16 (the motor's
        no-load speed through the gear).
    integral_tolerance : float
        Bryson's largest acceptable integral of the angle error (rad s), > 0. Default
        e_max x 0.1 s.
    q_op : array (4,), optional
        Operating pose of the linearisation (rad). Default ``Q_REF``.
    model : ArmParameters, optional
        The plant the design assumes (default the benchmark arm with no payload).
    velocity_filter : float
        Time constant T_f (s) of the velocity estimate. Default 5e-3.
    ts : float
        Control period (s), also the discretisation step. Default 1e-3.
    u_max : float
        Command saturation (V), also Bryson's command weight. Default 5.
    seed : int or None
        Unused (deterministic).
    backend : {"compiled", "casadi"}
        Who evaluates the law (:mod:`~nnpid_cosim.controllers.arm_controller`).

    Attributes
    ----------
    gain : numpy.ndarray, shape (4, 12)
        K on ``[q - r (rad), qd (rad/s), z (rad s)]``, in V/rad, V s/rad, V/(rad s).
    u_op : numpy.ndarray, shape (4,)
        Holding command at ``q_op`` (V).
    """

    def __init__(
        self,
        angle_tolerance: float = 0.0872664626,
        velocity_tolerance: float = 3.16,
        integral_tolerance: float = 0.00872664626,
        *,
        q_op=None,
        model: ArmParameters | None = None,
        velocity_filter: float = DEFAULT_VELOCITY_FILTER,
        ts: float = DEFAULT_TS,
        u_max: float = DEFAULT_U_MAX,
        seed: int | None = None,
        backend: str = "compiled",
    ) -> None:
        self.angle_tolerance = _positive(angle_tolerance, "angle_tolerance", "rad")
        self.velocity_tolerance = _positive(velocity_tolerance, "velocity_tolerance", "rad/s")
        self.integral_tolerance = _positive(integral_tolerance, "integral_tolerance", "rad s")
        q_op = Q_REF if q_op is None else q_op
        q_op = np.asarray(q_op, dtype=float).reshape(-1)
        if q_op.shape != (N_JOINTS,) or not np.all(np.isfinite(q_op)):
            raise ValueError(f"q_op must be 4 finite angles (rad), got {q_op!r}")
        model = ArmParameters() if model is None else model
        if not isinstance(model, ArmParameters):
            raise ValueError(f"model must be an ArmParameters, got {type(model).__name__}")
        self.q_op, self.model = q_op, model
        ts_checked = _positive(ts, "ts", "s")
        self.gain, self.u_op = lqr_i_design(
            model, q_op, ts_checked, self.angle_tolerance, self.velocity_tolerance,
            self.integral_tolerance, _positive(u_max, "u_max", "V"),
        )  # fmt: skip
        super().__init__(ts=ts, u_max=u_max, velocity_filter=velocity_filter, seed=seed,
                         backend=backend)  # fmt: skip

    def _extra_state(self) -> dict[str, np.ndarray]:
        return {"z_lqr": np.zeros(N_JOINTS)}

    def law_spec(self):
        """The CasADi law (:func:`~nnpid_cosim.controllers.laws.baseline_laws.lqr_i_spec`)."""
        from .laws.baseline_laws import lqr_i_spec

        return lqr_i_spec(self)
