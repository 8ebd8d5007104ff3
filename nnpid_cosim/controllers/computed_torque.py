"""Computed torque: inverse dynamics of the nominal CasADi arm model plus PD, a MIMO baseline.

With the measured angles :math:`y` (rad) for :math:`q`, the filtered-difference velocity
estimate :math:`\\hat{\\dot q}` (:func:`~nnpid_cosim.controllers.laws.arm_base.velocity_estimate`)
and the model :math:`\\hat M, \\hat c, \\hat G` of :mod:`nnpid_cosim.plants.arm` at the
assumed parameters (by default the benchmark's, with no payload), the commanded joint
acceleration and torque are

.. math::

    a = \\omega_n^2 (r - y) - 2\\zeta\\omega_n\\hat{\\dot q},\\qquad
    \\tau = \\hat M(y)\\,a + \\hat c(y, \\hat{\\dot q}) + \\hat G(y),

and the drive command inverts the quasi-static motor and drive
(:math:`\\tau = \\eta N k i - N^2 b_m \\dot q` with the assumed gear efficiency
:math:`\\eta`, :math:`R i = V_a - kN\\dot q`, :math:`V_a = (V_s/u_{max}) u`; the inductance,
L/R = 0.42 us, is neglected):

.. math::

    u = \\mathrm{sat}_{\\pm u_{max}}\\Big(\\frac{u_{max}}{V_s}\\Big[\\frac{R}{\\eta Nk}
        (\\tau + N^2 b_m\\hat{\\dot q}) + kN\\hat{\\dot q}\\Big]\\Big).

With the exact model, the true velocity and no saturation the error obeys
:math:`\\ddot e + 2\\zeta\\omega_n\\dot e + \\omega_n^2 e = 0` on every joint; for a step
(:math:`\\dot r = 0`) the angle follows :math:`\\omega_n^2/(s^2 + 2\\zeta\\omega_n s +
\\omega_n^2)`. The derivative acts on the measurement (the reference's derivative is not
measured), so a moving reference is tracked with a lag. The controller keeps its assumed
model whatever the plant does (a payload it is not told about; the mismatch task's weaker
motor, more friction and lossy gear).

:func:`bandwidth_rule` is the rule of the registered ``omega_n``: the largest
:math:`\\omega_n` (with :math:`\\zeta = 1`) whose designed response to the benchmark step needs
no more than :math:`u_{max}` on the nominal model.
"""

from __future__ import annotations

import numpy as np

from nnpid_cosim.plants.arm import shared_model
from nnpid_cosim.plants.parameters import Q0_HANGING, Q_REF, ArmParameters

from .arm_controller import DEFAULT_VELOCITY_FILTER, ArmController
from .base import DEFAULT_TS, DEFAULT_U_MAX, N_JOINTS

__all__ = ["ComputedTorque", "bandwidth_rule", "designed_step_command"]


def _per_joint(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape not in ((), (N_JOINTS,)) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0, a scalar or {N_JOINTS} per-joint values, "
                         f"got {value!r}")  # fmt: skip
    return np.broadcast_to(arr, (N_JOINTS,)).copy()


class ComputedTorque(ArmController):
    """Computed torque with PD error dynamics (see the module docstring).

    Parameters
    ----------
    omega_n : float or array (4,)
        Natural frequency of the designed error dynamics (rad/s), > 0. Default 6.0.
    zeta : float or array (4,)
        Damping ratio (1), > 0. Default 1 (critically damped).
    model : ArmParameters, optional
        The plant the controller assumes (default ``ArmParameters()``: the benchmark arm with
        no payload). It is kept on every task.
    velocity_filter : float
        Time constant T_f (s) of the velocity estimate. Default 5e-3.
    ts : float
        Control period (s). Default 1e-3.
    u_max : float
        Command saturation (V). Default 5.
    seed : int or None
        Unused (deterministic).
    backend : {"compiled", "casadi"}
        Who evaluates the law (:mod:`~nnpid_cosim.controllers.arm_controller`).
    """

    def __init__(
        self,
        omega_n=6.0,
        zeta=1.0,
        *,
        model: ArmParameters | None = None,
        velocity_filter: float = DEFAULT_VELOCITY_FILTER,
        ts: float = DEFAULT_TS,
        u_max: float = DEFAULT_U_MAX,
        seed: int | None = None,
        backend: str = "compiled",
    ) -> None:
        self.omega_n = _per_joint(omega_n, "omega_n")
        self.zeta = _per_joint(zeta, "zeta")
        if model is None:
            model = ArmParameters()
        if not isinstance(model, ArmParameters):
            raise ValueError(f"model must be an ArmParameters, got {type(model).__name__}")
        self.model = model
        super().__init__(ts=ts, u_max=u_max, velocity_filter=velocity_filter, seed=seed,
                         backend=backend)  # fmt: skip

    def law_spec(self):
        """The CasADi law (:func:`.laws.baseline_laws.computed_torque_spec`)."""
        from .laws.baseline_laws import computed_torque_spec

        return computed_torque_spec(self)


def designed_step_command(
    omega_n: float, model: ArmParameters | None = None, n_points: int = 400
) -> np.ndarray:
    """The command (V, unsaturated) of the designed response to the benchmark step.

    The critically damped error :math:`e(t) = \\Delta q\\,(1 + \\omega_n t)e^{-\\omega_n t}`
    from ``Q0_HANGING`` to ``Q_REF``, with its exact velocity and acceleration, through the
    inverse dynamics and the drive inversion of the module docstring, at ``n_points`` times
    over :math:`[0, 10/\\omega_n]`. Returns (n_points, 4).
    """
    model = ArmParameters() if model is None else model
    arm, p = shared_model(), model.to_vector()
    k, resistance, b_m = (float(v) for v in arm.motor_constants(p))
    n, drive = model.gear_ratio, model.command_limit / model.supply_voltage
    eta = model.gear_efficiency  # (eta * n) is n exactly for eta = 1
    dq = Q_REF - Q0_HANGING
    t = np.linspace(0.0, 10.0 / omega_n, n_points)[:, None]
    decay = np.exp(-omega_n * t)
    q = Q_REF - dq * (1.0 + omega_n * t) * decay
    qd = dq * omega_n**2 * t * decay
    qdd = dq * omega_n**2 * (1.0 - omega_n * t) * decay
    # M is symmetric: the transposed blocks of the mapped output are the matrices
    mass = np.asarray(arm.mass_matrix.map(n_points)(q.T, p)).T
    mass = mass.reshape(n_points, N_JOINTS, N_JOINTS)
    coriolis = np.asarray(arm.coriolis.map(n_points)(q.T, qd.T, p)).T
    gravity = np.asarray(arm.gravity_torque.map(n_points)(q.T, p)).T
    tau = np.einsum("tij,tj->ti", mass, qdd) + coriolis + gravity
    return drive * (resistance / (eta * n * k) * (tau + n * n * b_m * qd) + k * n * qd)


def bandwidth_rule(u_max: float = DEFAULT_U_MAX, model: ArmParameters | None = None) -> float:
    """The registered ``omega_n`` (rad/s): the largest for which the designed critically damped
    response to the benchmark step (:func:`designed_step_command`) needs at most ``u_max`` (V)
    on every joint at every time, on ``model`` (default the nominal arm). Bisection to
    1e-3 rad/s."""
    low, high = 0.1, 100.0
    while high - low > 1e-3:
        mid = 0.5 * (low + high)
        if np.abs(designed_step_command(mid, model)).max() <= u_max:
            low = mid
        else:
            high = mid
    return low
