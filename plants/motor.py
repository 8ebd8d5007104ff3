"""The paper's DC motor: circuit constants derived from its five published figures.

The paper gives, at the supply voltage V: the no-load speed w0, the stall torque T_s, the
no-load current I0 and the armature inductance L. With the steady-state equations of a
permanent-magnet DC motor with viscous friction b_m,

.. math::

    V = R i + k \\omega, \\qquad k i = b_m \\omega \\quad(\\text{no load}), \\qquad
    T_s = k V / R \\quad(\\text{stall}),

the constants follow uniquely:

.. math::

    k = \\frac{V}{\\omega_0 + V I_0 / T_s}, \\qquad R = \\frac{k V}{T_s}, \\qquad
    b_m = \\frac{k I_0}{\\omega_0}.

The functions are written with plain arithmetic so that they work on floats, numpy
arrays and CasADi symbols alike (the CasADi model and the FMU derive the constants from
the same figures, at run time).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["MotorConstants", "motor_constants", "motor_figures"]


@dataclass(frozen=True)
class MotorConstants:
    """Circuit constants of the DC motor.

    Attributes
    ----------
    torque_constant : float
        k_t = k_e (N m/A = V s/rad).
    resistance : float
        Armature resistance R (ohm).
    viscous_friction : float
        Motor viscous friction b_m (N m s/rad), at the motor shaft.
    inductance : float
        Armature inductance L (H).
    rotor_inertia : float
        Rotor inertia J_m (kg m^2).
    """

    torque_constant: Any
    resistance: Any
    viscous_friction: Any
    inductance: Any
    rotor_inertia: Any

    @property
    def electrical_time_constant(self) -> Any:
        """L / R (s)."""
        return self.inductance / self.resistance


def motor_constants(
    supply_voltage: Any,
    no_load_speed: Any,
    stall_torque: Any,
    no_load_current: Any,
    inductance: Any,
    rotor_inertia: Any,
) -> MotorConstants:
    """Derive k, R, b_m from the five figures (see the module docstring).

    Parameters
    ----------
    supply_voltage : float
        V (V).
    no_load_speed : float
        w0 (rad/s).
    stall_torque : float
        T_s (N m).
    no_load_current : float
        I0 (A).
    inductance : float
        L (H), passed through.
    rotor_inertia : float
        J_m (kg m^2), passed through.
    """
    k = supply_voltage / (no_load_speed + supply_voltage * no_load_current / stall_torque)
    resistance = k * supply_voltage / stall_torque
    friction = k * no_load_current / no_load_speed
    return MotorConstants(k, resistance, friction, inductance, rotor_inertia)


def motor_figures(constants: MotorConstants, supply_voltage: float) -> dict[str, float]:
    """Recompute the five figures from the circuit constants, independently of the derivation.

    Solves the steady state of ``V = R i + k w``, ``k i = b_m w`` (no load) and
    ``w = 0`` (stall) directly.

    Parameters
    ----------
    constants : MotorConstants
        The motor.
    supply_voltage : float
        V (V).

    Returns
    -------
    dict
        ``no_load_speed`` (rad/s), ``no_load_current`` (A), ``stall_torque`` (N m),
        ``stall_current`` (A), ``inductance`` (H), ``supply_voltage`` (V).
    """
    k = constants.torque_constant
    r = constants.resistance
    b = constants.viscous_friction
    # no load: V = R i + k w and k i = b w  =>  w = V / (k + R b / k)
    omega0 = supply_voltage / (k + r * b / k)
    return {
        "supply_voltage": supply_voltage,
        "no_load_speed": omega0,
        "no_load_current": b * omega0 / k,
        "stall_torque": k * supply_voltage / r,
        "stall_current": supply_voltage / r,
        "inductance": constants.inductance,
    }
