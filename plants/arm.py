"""The 4-DOF robot arm with DC-motor joints, derived by Lagrange in CasADi.

This module is the plant's single source of truth: the analytical plant, the linear
models, the optimal-control bound and the FMU are all generated from the CasADi functions
built here.

Kinematics (world z up)
    Joint 1 is the base yaw q1 about z; joints 2-4 are pitch joints whose axes are
    horizontal and perpendicular to the vertical plane that joint 1 rotates. The shoulder is
    on the z axis at height h0. Link j (j = 2, 3, 4) is a uniform slender rod of length
    l_j and mass m_j at elevation (from horizontal)

    .. math:: \\varphi_2 = q_2,\\quad \\varphi_3 = q_2 + q_3,\\quad \\varphi_4 = q_2+q_3+q_4,

    and a point payload m_p sits at the tip of link 4. In the rotating plane a point has
    horizontal distance rho and height z; its speed is
    :math:`v^2 = \\dot\\rho^2 + \\dot z^2 + \\rho^2 \\dot q_1^2`.

Energies
    .. math::

        T = \\tfrac12 J_b \\dot q_1^2 + \\sum_j \\Big[\\tfrac12 m_j v_{c,j}^2
            + \\tfrac12 \\frac{m_j l_j^2}{12}(\\dot\\varphi_j^2
            + \\dot q_1^2\\cos^2\\varphi_j)\\Big] + \\tfrac12 m_p v_p^2
            + \\tfrac12 N^2 J_m \\sum_i \\dot q_i^2,

        V = g\\Big(\\sum_j m_j z_{c,j} + m_p z_p\\Big).

    The last term of T is the rotor inertia reflected through the gear (the rotors'
    gyroscopic coupling with the links is neglected, the usual assumption for N >> 1).

Equations of motion (Lagrange)
    .. math::

        M(q)\\ddot q + c(q,\\dot q) + G(q) = \\tau_m + \\tau_d,\\qquad
        M = \\frac{\\partial^2 T}{\\partial\\dot q^2},\\quad
        c = \\frac{\\partial (M\\dot q)}{\\partial q}\\dot q - \\frac{\\partial T}{\\partial q},
        \\quad G = \\frac{\\partial V}{\\partial q},

    with the motor torque at the joint :math:`\\tau_m = \\eta N k i - N^2 b_m \\dot q`.

Gear efficiency
    :math:`\\eta \\in (0, 1]` (``gear_efficiency``) scales the electromagnetic torque
    delivered through the gear, :math:`\\eta N k i`; the motor side sees the full back-EMF
    :math:`k N \\dot q`, and the motor's viscous friction and rotor inertia stay reflected
    as :math:`N^2 b_m` and :math:`N^2 J_m`. It is the forward-driving efficiency applied in
    both directions of power flow: a real gear driven back by its load loses more (the
    link would see :math:`N k i / \\eta` while the motor brakes), but a sign-dependent
    efficiency switches at zero power, a discontinuity in the right-hand side that the
    fixed-step Radau Newton iteration, CVODE and the exact Jacobians of the linear models
    do not handle; the constant one keeps the model smooth (linear in i). With the
    default 1.0 the model multiplies by exactly 1: every result is the same to the bit.

Drive and armature (per joint, the full model)
    .. math::

        V_a = \\frac{V_s}{u_{max}}\\,\\mathrm{sat}_{u_{max}}(u),\\qquad
        L \\frac{di}{dt} = V_a - R i - k N \\dot q .

    L/R = 0.42 us: the electrical mode (about -2.4e6 1/s) is extremely stiff.

Quasi-static reduced model
    With L -> 0, :math:`i = (V_a - k N \\dot q)/R`; the state is (q, qd). Its error with
    eps = L/R is bounded by

    .. math:: |i - i_{qs}| \\le |i(0)-i_{qs}(0)|e^{-t/\\varepsilon}
              + \\varepsilon (kN/R)\\max|\\ddot q| .

Every function takes the parameter vector ``p`` (:data:`PARAMETER_NAMES` order) as an
input, so one compiled function (and one FMU) serves every payload and parameter set.
"""

from __future__ import annotations

from functools import cached_property, lru_cache

import casadi as ca
import numpy as np

from .motor import MotorConstants, motor_constants
from .parameters import N_JOINTS, PARAMETER_NAMES, ArmParameters

__all__ = [
    "ArmModel",
    "ParameterSymbols",
    "shared_model",
    "N_STATES",
    "N_STATES_QUASI_STATIC",
    "STATE_NAMES",
]

N_STATES = 3 * N_JOINTS
N_STATES_QUASI_STATIC = 2 * N_JOINTS
STATE_NAMES = tuple(
    [f"q[{j + 1}]" for j in range(N_JOINTS)]
    + [f"qd[{j + 1}]" for j in range(N_JOINTS)]
    + [f"i[{j + 1}]" for j in range(N_JOINTS)]
)


class ParameterSymbols:
    """Named access to the entries of a symbolic parameter vector (``par.gear_ratio``)."""

    def __init__(self, p: ca.SX) -> None:
        self._p = p

    def __getattr__(self, name: str) -> ca.SX:
        return self._p[PARAMETER_NAMES.index(name)]


def _motor(par: ParameterSymbols) -> MotorConstants:
    return motor_constants(
        par.supply_voltage,
        par.no_load_speed,
        par.stall_torque,
        par.no_load_current,
        par.armature_inductance,
        par.rotor_inertia,
    )


class ArmModel:
    """Symbolic model of the arm; every attribute is a :class:`casadi.Function`.

    Signals: ``x`` = [q(4) rad, qd(4) rad/s, i(4) A] (full model), ``xm`` = [q, qd]
    (quasi-static model), ``u`` (4,) drive command (V), ``tau_d`` (4,) external joint
    torques (N m), ``p`` the parameter vector (:data:`PARAMETER_NAMES` order, SI units).

    Examples
    --------
    >>> from nnpid_cosim.plants import ArmModel, ArmParameters, Q0_HANGING
    >>> model = ArmModel()
    >>> g = model.gravity_torque(Q0_HANGING, ArmParameters().to_vector())
    >>> float(abs(g).max()) < 1e-12      # the hanging pose is a zero-torque equilibrium
    True
    """

    def __init__(self) -> None:
        q = ca.SX.sym("q", N_JOINTS)
        qd = ca.SX.sym("qd", N_JOINTS)
        p = ca.SX.sym("p", len(PARAMETER_NAMES))
        par = ParameterSymbols(p)
        motor = _motor(par)
        kinetic, potential = self._energies(q, qd, par)
        # the rotor inertia reflected through the gears
        kinetic = kinetic + 0.5 * par.gear_ratio**2 * motor.rotor_inertia * ca.sumsqr(qd)

        mass = ca.hessian(kinetic, qd)[0]
        coriolis = ca.jacobian(ca.mtimes(mass, qd), q) @ qd - ca.gradient(kinetic, q)
        gravity = ca.gradient(potential, q)
        mass = ca.simplify(mass)
        self._q, self._qd, self._p = q, qd, p
        self._mass_expr, self._coriolis_expr, self._gravity_expr = mass, coriolis, gravity

        self.mass_matrix = ca.Function("arm_mass_matrix", [q, p], [mass], ["q", "p"], ["M"])
        self.coriolis = ca.Function("arm_coriolis", [q, qd, p], [coriolis], ["q", "qd", "p"], ["c"])
        self.gravity_torque = ca.Function(
            "arm_gravity_torque", [q, p], [gravity], ["q", "p"], ["G"]
        )
        self.energy = ca.Function(
            "arm_energy", [q, qd, p], [kinetic, potential], ["q", "qd", "p"], ["T", "V"]
        )

    # ------------------------------------------------------------------ kinematics
    @staticmethod
    def _energies(q: ca.SX, qd: ca.SX, par: ParameterSymbols) -> tuple[ca.SX, ca.SX]:
        """Kinetic and potential energy of base, links and payload (no rotors)."""
        yaw_rate = qd[0]
        lengths = [par.upper_arm_length, par.forearm_length, par.wrist_length]
        masses = [par.upper_arm_mass, par.forearm_mass, par.wrist_mass]
        kinetic = 0.5 * par.base_inertia * yaw_rate**2
        potential = 0
        rho_joint, z_joint = 0, par.shoulder_height  # position of the link's proximal joint
        rho_joint_dot, z_joint_dot = 0, 0
        phi, phi_dot = 0, 0
        for j in range(3):
            phi = phi + q[j + 1]
            phi_dot = phi_dot + qd[j + 1]
            length, mass = lengths[j], masses[j]
            # centre of mass of the rod
            rho_c = rho_joint + 0.5 * length * ca.cos(phi)
            z_c = z_joint + 0.5 * length * ca.sin(phi)
            rho_c_dot = rho_joint_dot - 0.5 * length * ca.sin(phi) * phi_dot
            z_c_dot = z_joint_dot + 0.5 * length * ca.cos(phi) * phi_dot
            v2 = rho_c_dot**2 + z_c_dot**2 + rho_c**2 * yaw_rate**2
            inertia = mass * length**2 / 12
            kinetic += 0.5 * mass * v2 + 0.5 * inertia * (
                phi_dot**2 + yaw_rate**2 * ca.cos(phi) ** 2
            )
            potential += mass * par.gravity * z_c
            # distal end of the rod = next joint
            rho_joint = rho_joint + length * ca.cos(phi)
            z_joint = z_joint + length * ca.sin(phi)
            rho_joint_dot = rho_joint_dot - length * ca.sin(phi) * phi_dot
            z_joint_dot = z_joint_dot + length * ca.cos(phi) * phi_dot
        # payload: point mass at the tip of link 4
        v2_tip = rho_joint_dot**2 + z_joint_dot**2 + rho_joint**2 * yaw_rate**2
        kinetic += 0.5 * par.payload * v2_tip
        potential += par.payload * par.gravity * z_joint
        return kinetic, potential

    # ------------------------------------------------------------------ dynamics
    def _acceleration(self, current: ca.SX, tau_d: ca.SX) -> ca.SX:
        """Joint accelerations for a given armature current (symbolic in q, qd, p)."""
        par = ParameterSymbols(self._p)
        motor = _motor(par)
        n = par.gear_ratio
        # eta N k i: (eta * N) is N exactly for eta = 1, so the default is bit-identical
        torque = n * par.gear_efficiency * motor.torque_constant * current
        tau_motor = torque - n**2 * motor.viscous_friction * self._qd
        rhs = tau_motor + tau_d - self._coriolis_expr - self._gravity_expr
        return ca.solve(self._mass_expr, rhs)

    def armature_voltage(self, u: ca.SX, par: ParameterSymbols) -> ca.SX:
        """V_a = V_s / u_max * sat(u) (V) of the bipolar H-bridge average model."""
        u_sat = ca.fmin(ca.fmax(u, -par.command_limit), par.command_limit)
        return par.supply_voltage / par.command_limit * u_sat

    @cached_property
    def _signals(self) -> dict[str, ca.SX]:
        return {
            "i": ca.SX.sym("i", N_JOINTS),
            "u": ca.SX.sym("u", N_JOINTS),
            "tau_d": ca.SX.sym("tau_d", N_JOINTS),
        }

    @cached_property
    def rhs(self) -> ca.Function:
        """Full model ``xdot = rhs(x, u, tau_d, p)`` with the armature current as a state."""
        s = self._signals
        par = ParameterSymbols(self._p)
        motor = _motor(par)
        v_a = self.armature_voltage(s["u"], par)
        qdd = self._acceleration(s["i"], s["tau_d"])
        di = v_a - motor.resistance * s["i"] - motor.torque_constant * par.gear_ratio * self._qd
        di = di / motor.inductance
        x = ca.vertcat(self._q, self._qd, s["i"])
        return ca.Function(
            "arm_rhs",
            [x, s["u"], s["tau_d"], self._p],
            [ca.vertcat(self._qd, qdd, di)],
            ["x", "u", "tau_d", "p"],
            ["xdot"],
        )

    @cached_property
    def quasi_static_current(self) -> ca.Function:
        """``i = (V_a - k N qd) / R`` (A): the current of the reduced model."""
        s = self._signals
        par = ParameterSymbols(self._p)
        motor = _motor(par)
        v_a = self.armature_voltage(s["u"], par)
        i_qs = (v_a - motor.torque_constant * par.gear_ratio * self._qd) / motor.resistance
        return ca.Function(
            "arm_quasi_static_current",
            [self._qd, s["u"], self._p],
            [i_qs],
            ["qd", "u", "p"],
            ["i"],
        )

    @cached_property
    def rhs_quasi_static(self) -> ca.Function:
        """Reduced model ``xmdot = rhs_quasi_static(xm, u, tau_d, p)``, xm = [q, qd]."""
        s = self._signals
        i_qs = self.quasi_static_current(self._qd, s["u"], self._p)
        qdd = self._acceleration(i_qs, s["tau_d"])
        xm = ca.vertcat(self._q, self._qd)
        return ca.Function(
            "arm_rhs_quasi_static",
            [xm, s["u"], s["tau_d"], self._p],
            [ca.vertcat(self._qd, qdd)],
            ["xm", "u", "tau_d", "p"],
            ["xmdot"],
        )

    @cached_property
    def acceleration(self) -> ca.Function:
        """``qdd = acceleration(q, qd, i, tau_d, p)`` (rad/s^2) for a given current."""
        s = self._signals
        qdd = self._acceleration(s["i"], s["tau_d"])
        return ca.Function(
            "arm_acceleration",
            [self._q, self._qd, s["i"], s["tau_d"], self._p],
            [qdd],
            ["q", "qd", "i", "tau_d", "p"],
            ["qdd"],
        )

    @cached_property
    def motor_constants(self) -> ca.Function:
        """``[k, R, b_m] = motor_constants(p)``: the derived circuit constants."""
        par = ParameterSymbols(self._p)
        motor = _motor(par)
        return ca.Function(
            "arm_motor_constants",
            [self._p],
            [motor.torque_constant, motor.resistance, motor.viscous_friction],
            ["p"],
            ["k", "R", "b_m"],
        )

    def holding_command(self, q: np.ndarray, params: ArmParameters) -> np.ndarray:
        """Drive command u (V) that holds the arm at rest at pose ``q`` (rad) against gravity.

        At rest ``eta N k i = G(q)`` and ``V_a = R i``, so
        ``u = u_max/V_s * R G / (eta N k)`` (gear efficiency eta). Values beyond the command
        limit mean the pose cannot be held.
        """
        p = params.to_vector()
        k, resistance, _ = (float(v) for v in self.motor_constants(p))
        gravity = np.asarray(self.gravity_torque(np.asarray(q, float), p)).reshape(-1)
        current = gravity / (params.gear_efficiency * params.gear_ratio * k)
        return params.command_limit / params.supply_voltage * resistance * current


@lru_cache(maxsize=1)
def shared_model() -> ArmModel:
    """One :class:`ArmModel` per process (building the symbolic model takes ~0.1 s)."""
    return ArmModel()
