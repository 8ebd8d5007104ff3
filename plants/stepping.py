"""Stiff-safe fixed-step integration of the arm over one communication step.

The full model has an electrical mode at about -R/L = -2.4e6 1/s, so an explicit scheme
would need sub-microsecond steps. Two schemes are provided, both as CasADi functions
``(x, u, tau_d, p) -> (x_next, residual)`` that the FMU generator turns into C:

``"radau5"`` (default)
    The 3-stage Radau IIA collocation method (order 5, L-stable, stiffly accurate) on the
    **full** model, inputs held over the step (zero-order hold). With stage increments
    :math:`Z_s = h\\sum_l a_{sl} f(x_0 + Z_l)`, the stage equations of the current are linear
    and are eliminated exactly, per joint,

    .. math:: Z^i = \\tfrac1R\\big(I - (I + \\tfrac{hR}{L}A)^{-1}\\big)
              \\big((V_a - R i_0 - kN\\dot q_0)\\mathbf 1 - kN Z^{\\dot q}\\big),

    as are the position stages :math:`Z^q = hA(\\dot q_0\\mathbf 1 + Z^{\\dot q})`. What
    remains is a 12-dimensional nonlinear system in the rate stages, solved by a fixed
    number of simplified-Newton iterations (the iteration matrix uses the exact Jacobian
    of the acceleration at the start of the substep). ``residual`` is the max-norm of
    the stage equations after the last iteration (rad/s): check it, a fixed-iteration
    Newton cannot report non-convergence any other way.

``"quasi-static"``
    The reduced model with :math:`i = (V_a - kN\\dot q)/R` (L -> 0), integrated with the
    classical Runge-Kutta scheme; the reduced model is not stiff. The current output is the
    quasi-static one. Its error against the full model is bounded in
    :mod:`nnpid_cosim.plants.arm`.

``substeps`` splits the step into equal substeps (inputs still held).
"""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np

from nnpid_cosim.constants import STEP
from nnpid_cosim.errors import check_choice

from .arm import N_STATES, ArmModel, ParameterSymbols, shared_model
from .parameters import N_JOINTS, PARAMETER_NAMES

__all__ = [
    "SCHEMES",
    "check_step_settings",
    "step_function",
    "substep_function",
    "RADAU_A",
    "RADAU_C",
]

SCHEMES = ("radau5", "quasi-static")

_S6 = math.sqrt(6.0)
#: Butcher matrix of the 3-stage Radau IIA method.
RADAU_A = np.array(
    [
        [(88 - 7 * _S6) / 360, (296 - 169 * _S6) / 1800, (-2 + 3 * _S6) / 225],
        [(296 + 169 * _S6) / 1800, (88 + 7 * _S6) / 360, (-2 - 3 * _S6) / 225],
        [(16 - _S6) / 36, (16 + _S6) / 36, 1 / 9],
    ]
)
#: Nodes of the 3-stage Radau IIA method.
RADAU_C = np.array([(4 - _S6) / 10, (4 + _S6) / 10, 1.0])


def check_step_settings(scheme: str, h: float, substeps: int, newton_iterations: int) -> None:
    """Raise ValueError naming the bad setting and what is accepted."""
    check_choice("stepping scheme", scheme, SCHEMES)
    if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
        raise ValueError(f"step size h must be a positive number of seconds, got {h!r}")
    if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    if not (isinstance(newton_iterations, (int, np.integer)) and newton_iterations >= 1):
        raise ValueError(f"newton_iterations must be an integer >= 1, got {newton_iterations!r}")


def _radau_substep(model: ArmModel, newton_iterations: int) -> ca.Function:
    """One Radau IIA substep of length ``h`` (s, an input) on the full model."""
    x = ca.SX.sym("x", N_STATES)
    u = ca.SX.sym("u", N_JOINTS)
    tau_d = ca.SX.sym("tau_d", N_JOINTS)
    p = ca.SX.sym("p", len(PARAMETER_NAMES))
    h = ca.SX.sym("h")
    q0, qd0, i0 = x[:N_JOINTS], x[N_JOINTS : 2 * N_JOINTS], x[2 * N_JOINTS :]
    k, resistance, _ = model.motor_constants(p)
    inductance = p[PARAMETER_NAMES.index("armature_inductance")]
    gear = p[PARAMETER_NAMES.index("gear_ratio")]
    k_emf = k * gear
    v_a = model.armature_voltage(u, ParameterSymbols(p))
    a = ca.DM(RADAU_A)
    alpha = h * resistance / inductance
    # E = (I - (I + alpha A)^-1) / R, the exact elimination of the current stages
    elim = (ca.DM.eye(3) - ca.inv(ca.DM.eye(3) + alpha * a)) / resistance
    ones = ca.DM.ones(1, 3)

    z = ca.SX.sym("z", N_JOINTS, 3)  # rate-stage increments, joints x stages

    def stages(zqd: ca.SX) -> tuple[list, ca.SX, ca.SX]:
        zq = h * ca.mtimes(qd0 @ ones + zqd, a.T)
        b = (v_a - resistance * i0 - k_emf * qd0) @ ones - k_emf * zqd
        zi = ca.mtimes(b, elim.T)
        acc = [
            model.acceleration(q0 + zq[:, s], qd0 + zqd[:, s], i0 + zi[:, s], tau_d, p)
            for s in range(3)
        ]
        return acc, zq, zi

    acc, _, _ = stages(z)
    residual = z - h * ca.mtimes(ca.horzcat(*acc), a.T)
    zvec, rvec = ca.vec(z), ca.vec(residual)
    residual_fn = ca.Function("radau_residual", [zvec, x, u, tau_d, p, h], [rvec])

    # Simplified Newton: the iteration matrix uses the Jacobian of the acceleration at the
    # start of the step (one Jacobian and one inverse per substep, not per iteration).
    i_qs = (v_a - k_emf * qd0) / resistance
    acc_x0 = model.acceleration(q0, qd0, i0, tau_d, p)
    jac_x0 = ca.jacobian(acc_x0, x)
    _, zq_lin, zi_lin = stages(z)
    acc_lin = [acc_x0 + jac_x0 @ ca.vertcat(zq_lin[:, s], z[:, s], zi_lin[:, s]) for s in range(3)]
    residual_lin = ca.vec(z - h * ca.mtimes(ca.horzcat(*acc_lin), a.T))
    iteration_matrix_inv = ca.inv(ca.jacobian(residual_lin, zvec))

    # initial guess: constant acceleration at the quasi-static current
    acc0 = model.acceleration(q0, qd0, i_qs, tau_d, p)
    zk = ca.vec(h * acc0 @ ca.DM(RADAU_C).T)
    for _ in range(newton_iterations):
        zk = zk - iteration_matrix_inv @ residual_fn(zk, x, u, tau_d, p, h)
    final_residual = ca.mmax(ca.fabs(residual_fn(zk, x, u, tau_d, p, h)))
    zqd = ca.reshape(zk, N_JOINTS, 3)
    _, zq, zi = stages(zqd)
    x_next = ca.vertcat(q0 + zq[:, 2], qd0 + zqd[:, 2], i0 + zi[:, 2])
    return ca.Function(
        "arm_radau_substep", [x, u, tau_d, p, h], [x_next, final_residual],
        ["x", "u", "tau_d", "p", "h"], ["x_next", "residual"],
    )  # fmt: skip


def _rk4_quasi_static_substep(model: ArmModel) -> ca.Function:
    """One classical RK4 substep of the quasi-static reduced model (x keeps 12 entries)."""
    x = ca.SX.sym("x", N_STATES)
    u = ca.SX.sym("u", N_JOINTS)
    tau_d = ca.SX.sym("tau_d", N_JOINTS)
    p = ca.SX.sym("p", len(PARAMETER_NAMES))
    h = ca.SX.sym("h")
    xm = x[: 2 * N_JOINTS]
    f = model.rhs_quasi_static
    k1 = f(xm, u, tau_d, p)
    k2 = f(xm + h / 2 * k1, u, tau_d, p)
    k3 = f(xm + h / 2 * k2, u, tau_d, p)
    k4 = f(xm + h * k3, u, tau_d, p)
    xm_next = xm + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    i_next = model.quasi_static_current(xm_next[N_JOINTS:], u, p)
    return ca.Function(
        "arm_rk4_qs_substep", [x, u, tau_d, p, h], [ca.vertcat(xm_next, i_next), ca.DM(0.0)],
        ["x", "u", "tau_d", "p", "h"], ["x_next", "residual"],
    )  # fmt: skip


@lru_cache(maxsize=16)
def substep_function(scheme: str = "radau5", newton_iterations: int = 3) -> ca.Function:
    """One substep as a CasADi function with the step length as an input.

    ``arm_<scheme>_substep(x[12], u[4], tau_d[4], p[NP], h) -> (x_next[12], residual)``;
    the FMU generator emits C for it and loops over substeps of any communication step.
    """
    check_step_settings(scheme, 1.0, 1, newton_iterations)
    model = shared_model()
    if scheme == "radau5":
        return _radau_substep(model, newton_iterations)
    return _rk4_quasi_static_substep(model)


def step_function(
    scheme: str = "radau5",
    h: float = STEP,
    substeps: int = 1,
    newton_iterations: int = 3,
) -> ca.Function:
    """The plant's step over one communication step as a CasADi function.

    Parameters
    ----------
    scheme : {"radau5", "quasi-static"}
        Integration scheme (see the module docstring).
    h : float
        Communication step (s), > 0. Default 1 ms.
    substeps : int
        Equal substeps per communication step (>= 1).
    newton_iterations : int
        Newton iterations per Radau substep (>= 1); ignored by "quasi-static".

    Returns
    -------
    casadi.Function
        ``arm_step(x[12], u[4], tau_d[4], p[NP]) -> (x_next[12], residual)`` with x =
        [q (rad), qd (rad/s), i (A)], u the drive command (V), tau_d external torques
        (N m), p the parameter vector; ``residual`` the largest Newton residual over the
        substeps (rad/s; 0 for "quasi-static").
    """
    check_step_settings(scheme, h, substeps, newton_iterations)
    sub = substep_function(scheme, int(newton_iterations))
    x = ca.MX.sym("x", N_STATES)
    u = ca.MX.sym("u", N_JOINTS)
    tau_d = ca.MX.sym("tau_d", N_JOINTS)
    p = ca.MX.sym("p", len(PARAMETER_NAMES))
    hs = float(h) / int(substeps)
    xk, worst = x, ca.MX(0.0)
    for _ in range(int(substeps)):
        xk, res = sub(xk, u, tau_d, p, hs)
        worst = ca.fmax(worst, res)
    return ca.Function(
        "arm_step", [x, u, tau_d, p], [xk, worst],
        ["x", "u", "tau_d", "p"], ["x_next", "residual"],
    )  # fmt: skip
