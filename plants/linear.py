"""Linear models of the plant for classical analysis, as python-control systems.

Two models:

:func:`joint_state_space`
    One joint as a DC motor driving its reflected rotor inertia plus a constant load
    inertia, with gravity and coupling removed:

    .. math::

        J\\ddot\\theta = \\eta N k i - N^2 b_m\\dot\\theta + \\tau_d,\\qquad
        L\\,\\frac{di}{dt} = \\frac{V_s}{u_{max}}u - R i - kN\\dot\\theta,\\qquad
        J = N^2 J_m + J_{load},

    with the gear efficiency :math:`\\eta` on the motor's torque only (the back-EMF is
    :math:`kN\\dot\\theta`, :mod:`nnpid_cosim.plants.arm`); states (theta rad, omega rad/s,
    i A), inputs (u V, tau_d N m), output theta (rad), or the second-order model without the
    inductance (``include_inductance=False``).

:func:`linearize`
    The full nonlinear arm linearised exactly (CasADi Jacobians, no finite differences)
    around an operating point, as a 12-state (or 8-state quasi-static) ``control.StateSpace``
    with named states, inputs ``u[1..4]``, ``tau_d[1..4]`` and outputs ``q``, ``qd``, ``i``.
    The drive saturation is linearised in its linear range.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import control
import numpy as np

from .arm import STATE_NAMES, shared_model
from .motor import motor_constants
from .parameters import N_JOINTS, ArmParameters

__all__ = ["joint_state_space", "joint_transfer_function", "joint_load_inertia", "linearize"]


def _check_joint(joint: int) -> int:
    if not isinstance(joint, (int, np.integer)) or not 1 <= joint <= N_JOINTS:
        raise ValueError(f"joint must be 1, 2, 3 or 4, got {joint!r}")
    return int(joint)


def joint_load_inertia(params: ArmParameters, joint: int, q: np.ndarray) -> float:
    """The link inertia a joint sees at pose ``q`` (kg m^2): M_jj(q) minus N^2 J_m.

    Parameters
    ----------
    params : ArmParameters
        Plant parameters.
    joint : int
        Joint number, 1..4.
    q : array_like
        Pose (rad), 4 angles.
    """
    joint = _check_joint(joint)
    mass = np.asarray(shared_model().mass_matrix(np.asarray(q, float), params.to_vector()))
    return float(mass[joint - 1, joint - 1] - params.gear_ratio**2 * params.rotor_inertia)


@dataclass(frozen=True)
class _JointPhysics:
    """The constants of one joint's linear model (SI units)."""

    inertia: float  # J = N^2 J_m + J_load (kg m^2)
    kn: float  # k N (back-EMF, V s/rad)
    torque_gain: float  # eta k N (torque at the joint per ampere, N m/A)
    efficiency: float  # eta (1)
    damping: float  # N^2 b_m (N m s/rad)
    drive_gain: float  # V_s / u_max (1)
    resistance: float  # R (ohm)
    inductance: float  # L (H)


def _joint_physics(
    params: ArmParameters | None, joint: int, load_inertia: float | None, q: np.ndarray | None
) -> tuple[ArmParameters, int, _JointPhysics]:
    from .parameters import Q_REF

    params = ArmParameters() if params is None else params
    joint = _check_joint(joint)
    if load_inertia is None:
        load_inertia = joint_load_inertia(params, joint, Q_REF if q is None else q)
    if not np.isfinite(load_inertia) or load_inertia < 0:
        raise ValueError(f"load_inertia must be a finite value >= 0 kg m^2, got {load_inertia!r}")
    m = motor_constants(
        params.supply_voltage, params.no_load_speed, params.stall_torque,
        params.no_load_current, params.armature_inductance, params.rotor_inertia,
    )  # fmt: skip
    n = params.gear_ratio
    physics = _JointPhysics(
        inertia=n**2 * m.rotor_inertia + load_inertia, kn=m.torque_constant * n,
        torque_gain=params.gear_efficiency * (m.torque_constant * n),
        efficiency=params.gear_efficiency, damping=n**2 * m.viscous_friction,
        drive_gain=params.supply_voltage / params.command_limit,
        resistance=m.resistance, inductance=m.inductance,
    )  # fmt: skip
    return params, joint, physics


def joint_state_space(
    params: ArmParameters | None = None,
    joint: int = 1,
    load_inertia: float | None = None,
    q: np.ndarray | None = None,
    include_inductance: bool = True,
) -> control.StateSpace:
    """Linear model of one joint: DC motor plus reflected and load inertia.

    Parameters
    ----------
    params : ArmParameters, optional
        Plant parameters (default the benchmark's).
    joint : int
        Joint number 1..4 (names the signals; selects the load inertia).
    load_inertia : float, optional
        Load inertia at the joint (kg m^2). Default: the link inertia M_jj(q) - N^2 J_m at
        pose ``q``.
    q : array_like, optional
        Pose (rad) for the default load inertia; default the benchmark reference Q_REF.
    include_inductance : bool
        Keep the armature current as a state (3 states) or drop it (2 states, L -> 0).

    Returns
    -------
    control.StateSpace
        Inputs ``u`` (V) and ``tau_d`` (N m); outputs ``q`` (rad); states ``q``, ``qd``
        (and ``i``). Continuous time.
    """
    params, joint, jp = _joint_physics(params, joint, load_inertia, q)
    inertia, kn, damping, drive_gain = jp.inertia, jp.kn, jp.damping, jp.drive_gain
    gain = jp.torque_gain  # eta k N; exactly k N for eta = 1
    tag = f"[{joint}]"
    if include_inductance:
        a = [[0, 1, 0], [0, -damping / inertia, gain / inertia], [0, -kn / jp.inductance,
             -jp.resistance / jp.inductance]]  # fmt: skip
        b = [[0, 0], [0, 1 / inertia], [drive_gain / jp.inductance, 0]]
        states = [f"q{tag}", f"qd{tag}", f"i{tag}"]
    else:
        a = [[0, 1], [0, -(damping + jp.efficiency * kn**2 / jp.resistance) / inertia]]
        b = [[0, 0], [gain * drive_gain / (jp.resistance * inertia), 1 / inertia]]
        states = [f"q{tag}", f"qd{tag}"]
    c = [[1] + [0] * (len(states) - 1)]
    return control.ss(
        a, b, c, [[0, 0]], inputs=[f"u{tag}", f"tau_d{tag}"], outputs=[f"q{tag}"],
        states=states, name=f"joint{joint}",
    )  # fmt: skip


def joint_transfer_function(
    params: ArmParameters | None = None,
    joint: int = 1,
    load_inertia: float | None = None,
    q: np.ndarray | None = None,
    include_inductance: bool = True,
) -> control.TransferFunction:
    """Transfer function u (V) -> q (rad) of :func:`joint_state_space`, formed analytically.

    .. math::

        \\frac{q}{u}(s) = \\frac{(V_s/u_{max})\\,\\eta kN}
        {s\\,[(Js + N^2 b_m)(Ls + R) + \\eta (kN)^2]}

    (with L = 0 when ``include_inductance`` is False). Arguments as for
    :func:`joint_state_space`.
    """
    params, joint, jp = _joint_physics(params, joint, load_inertia, q)
    inductance = jp.inductance if include_inductance else 0.0
    mech = np.array([jp.inertia, jp.damping])
    elec = np.array([inductance, jp.resistance])
    den = np.polyadd(np.polymul(mech, elec), [jp.efficiency * jp.kn**2])
    den = np.polymul(den, [1.0, 0.0])
    num = [jp.drive_gain * jp.torque_gain]
    return control.tf(
        num, np.trim_zeros(den, "f"), inputs=[f"u[{joint}]"], outputs=[f"q[{joint}]"],
        name=f"joint{joint}",
    )  # fmt: skip


def linearize(
    params: ArmParameters | None,
    q_op: np.ndarray,
    qd_op: np.ndarray | None = None,
    u_op: np.ndarray | None = None,
    tau_d_op: np.ndarray | None = None,
    model: str = "full",
) -> control.StateSpace:
    """Exact linearisation of the nonlinear arm at an operating point.

    Parameters
    ----------
    params : ArmParameters or None
        Plant parameters (None: the benchmark's).
    q_op : array_like
        Operating pose (rad), 4 angles.
    qd_op : array_like, optional
        Operating joint rates (rad/s); default zero.
    u_op : array_like, optional
        Operating drive command (V); default the command that holds ``q_op`` at rest
        against gravity (:meth:`ArmModel.holding_command`), so that (q_op, 0) is an
        equilibrium.
    tau_d_op : array_like, optional
        Operating external torques (N m); default zero.
    model : {"full", "quasi-static"}
        12 states (with currents) or 8 states.

    Returns
    -------
    control.StateSpace
        d(dx)/dt = A dx + B d(u, tau_d), d(q, qd, i) = C dx + D d(u, tau_d): deviations from
        the operating point, with named states, inputs ``u[1..4]``, ``tau_d[1..4]`` and
        outputs ``q[1..4]``, ``qd[1..4]``, ``i[1..4]``.
    """
    params = ArmParameters() if params is None else params
    arm = shared_model()
    p = params.to_vector()
    q_op = _vector(q_op, "q_op")
    qd_op = np.zeros(N_JOINTS) if qd_op is None else _vector(qd_op, "qd_op")
    tau_op = np.zeros(N_JOINTS) if tau_d_op is None else _vector(tau_d_op, "tau_d_op")
    u_op = arm.holding_command(q_op, params) if u_op is None else _vector(u_op, "u_op")
    if np.any(np.abs(u_op) >= params.command_limit):
        raise ValueError(
            f"u_op = {u_op} V reaches the drive's saturation (+-{params.command_limit} V): the "
            "linearisation would be that of a saturated input"
        )
    x = ca.SX.sym("x", 3 * N_JOINTS)
    u = ca.SX.sym("u", N_JOINTS)
    tau = ca.SX.sym("tau_d", N_JOINTS)
    i_op = np.asarray(arm.quasi_static_current(qd_op, u_op, p)).reshape(-1)
    if model == "full":
        f = arm.rhs(x, u, tau, p)
        state = x
        x_op = np.concatenate([q_op, qd_op, i_op])
        y = x
        names = list(STATE_NAMES)
    elif model == "quasi-static":
        state = x[: 2 * N_JOINTS]
        f = arm.rhs_quasi_static(state, u, tau, p)
        x_op = np.concatenate([q_op, qd_op])
        y = ca.vertcat(state, arm.quasi_static_current(state[N_JOINTS:], u, p))
        names = list(STATE_NAMES[: 2 * N_JOINTS])
    else:
        raise ValueError(f"model must be 'full' or 'quasi-static', got {model!r}")
    inputs = ca.vertcat(u, tau)
    jac = ca.Function(
        "lin", [state, inputs],
        [ca.jacobian(f, state), ca.jacobian(f, inputs), ca.jacobian(y, state),
         ca.jacobian(y, inputs)],
    )  # fmt: skip
    a, b, c, d = (np.asarray(m) for m in jac(x_op, np.concatenate([u_op, tau_op])))
    input_names = [f"u[{j + 1}]" for j in range(N_JOINTS)] + [
        f"tau_d[{j + 1}]" for j in range(N_JOINTS)
    ]
    return control.ss(
        a, b, c, d, states=names, inputs=input_names, outputs=list(STATE_NAMES),
        name="arm_linearized",
    )  # fmt: skip


def _vector(value: object, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=float).reshape(-1)
    if array.shape != (N_JOINTS,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be 4 finite numbers, got {value!r}")
    return array
