"""Parameters of the benchmark plant: the paper's DC motor and this project's 4-DOF arm.

One table, :data:`PARAMETER_TABLE`, is the single source of truth for every plant
parameter: its name, default, SI unit, description, where the value comes from (the paper
or this project's assumption) and the accepted range. :class:`ArmParameters` is built from
it, the CasADi model takes the parameters as a vector in the table's order, and the FMU's
variable table is generated from it; the table of docs/architecture.md section 4.5 is
checked against it by ``tests/test_readme.py``.

The motor is described, as in the paper, by five figures (supply voltage, no-load speed,
stall torque, no-load current, armature inductance) plus an assumed rotor inertia; the
circuit constants follow from them (:mod:`nnpid_cosim.plants.motor`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from nnpid_cosim.constants import N_JOINTS, U_MAX
from nnpid_cosim.errors import choice_message, range_message

__all__ = [
    "ParameterSpec",
    "PARAMETER_TABLE",
    "PARAMETER_NAMES",
    "ArmParameters",
    "Q0_HANGING",
    "Q_REF",
    "N_JOINTS",
]


#: Initial pose of every benchmark scenario: the arm hangs down at rest (rad).
Q0_HANGING = np.radians([0.0, -90.0, 0.0, 0.0])
#: The benchmark's step reference (rad).
Q_REF = np.radians([45.0, -30.0, 60.0, 30.0])


@dataclass(frozen=True)
class ParameterSpec:
    """One plant parameter.

    Parameters
    ----------
    name : str
        Field name (also the FMU parameter name).
    default : float
        Default value in ``unit``.
    unit : str
        SI unit ("V", "rad/s", "N.m", "A", "H", "kg.m2", "1", "m", "kg", "m/s2").
    description : str
        What the parameter is.
    source : str
        "paper" or "assumed" (this project's documented assumption).
    lower, upper : float
        Accepted range; ``lower_open`` says whether ``lower`` itself is excluded.
    lower_open : bool
        True when the lower bound is strict (a length must be > 0).
    """

    name: str
    default: float
    unit: str
    description: str
    source: str
    lower: float
    upper: float = math.inf
    lower_open: bool = True

    def accepts(self, value: float) -> bool:
        """Whether ``value`` lies in the accepted range (NaN never does)."""
        if not math.isfinite(value):
            return False
        above = value > self.lower if self.lower_open else value >= self.lower
        return above and value <= self.upper

    def range_text(self) -> str:
        """The accepted range as text, e.g. ``(0, inf)`` or ``[0, 50]``."""
        left = "(" if self.lower_open else "["
        right = "inf)" if math.isinf(self.upper) else f"{self.upper:g}]"
        return f"{left}{self.lower:g}, {right}"


PARAMETER_TABLE: tuple[ParameterSpec, ...] = (
    # --- DC motor (identical at every joint): the paper's five figures, plus J_m ---
    ParameterSpec("supply_voltage", 6.0, "V", "motor supply (rated) voltage", "paper", 0.0),
    ParameterSpec(
        "no_load_speed", 316.0, "rad/s", "motor no-load speed at the supply voltage", "paper", 0.0
    ),
    ParameterSpec(
        "stall_torque", 0.402, "N.m", "motor stall torque at the supply voltage", "paper", 0.0
    ),
    ParameterSpec(
        "no_load_current", 0.008, "A", "motor no-load current at the supply voltage", "paper", 0.0
    ),
    ParameterSpec("armature_inductance", 0.12e-6, "H", "armature inductance L", "paper", 0.0),
    ParameterSpec("rotor_inertia", 1.0e-6, "kg.m2", "motor rotor inertia J_m", "assumed", 0.0),
    # --- drive and gearing ---
    ParameterSpec(
        "command_limit",
        U_MAX,
        "V",
        "controller command range +-u_max; armature "
        "voltage = supply_voltage/command_limit * sat(u)",
        "assumed",
        0.0,
    ),
    ParameterSpec(
        "gear_ratio",
        100.0,
        "1",
        "gear ratio N (motor speed / joint speed), every joint",
        "assumed",
        0.0,
    ),
    ParameterSpec(
        "gear_efficiency",
        1.0,
        "1",
        "gear efficiency eta, every joint: motor torque at the joint eta N k i, back-EMF "
        "k N qd unchanged, in both directions of power flow (1: ideal gear)",
        "assumed",
        0.0,
        1.0,
    ),
    # --- arm geometry and masses ---
    ParameterSpec(
        "base_inertia",
        1.0e-3,
        "kg.m2",
        "inertia of the rotating base about z",
        "assumed",
        0.0,
        lower_open=False,
    ),
    ParameterSpec(
        "shoulder_height",
        0.10,
        "m",
        "height of the shoulder (joint 2) above the base",
        "assumed",
        0.0,
        lower_open=False,
    ),
    ParameterSpec("upper_arm_length", 0.25, "m", "link 2 length l2", "assumed", 0.0),
    ParameterSpec(
        "upper_arm_mass", 0.40, "kg", "link 2 mass m2 (uniform slender rod)", "assumed", 0.0
    ),
    ParameterSpec("forearm_length", 0.25, "m", "link 3 length l3", "assumed", 0.0),
    ParameterSpec(
        "forearm_mass", 0.30, "kg", "link 3 mass m3 (uniform slender rod)", "assumed", 0.0
    ),
    ParameterSpec("wrist_length", 0.10, "m", "link 4 length l4", "assumed", 0.0),
    ParameterSpec("wrist_mass", 0.10, "kg", "link 4 mass m4 (uniform slender rod)", "assumed", 0.0),
    ParameterSpec(
        "payload",
        0.0,
        "kg",
        "point mass at the tip of link 4 (0 no load, 2 max load)",
        "assumed",
        0.0,
        50.0,
        lower_open=False,
    ),
    ParameterSpec(
        "gravity",
        9.81,
        "m/s2",
        "gravitational acceleration (world z up)",
        "assumed",
        0.0,
        lower_open=False,
    ),
)

PARAMETER_NAMES: tuple[str, ...] = tuple(spec.name for spec in PARAMETER_TABLE)
_SPECS = {spec.name: spec for spec in PARAMETER_TABLE}


@dataclass(frozen=True)
class ArmParameters:
    """All parameters of the benchmark plant (see :data:`PARAMETER_TABLE`).

    Every field is a float in SI units; the defaults are the benchmark's. Construction
    validates every field: a value outside its accepted range (a negative mass, length or
    gear ratio, a gear efficiency outside (0, 1], a NaN) or one that is not a number (a
    string, even ``"0.8"``, or a boolean) raises :class:`ValueError` naming the field and
    the range.

    Parameters
    ----------
    supply_voltage : float
        Motor supply voltage (V). Paper: 6 V.
    no_load_speed : float
        Motor no-load speed (rad/s). Paper: 316 rad/s.
    stall_torque : float
        Motor stall torque (N m). Paper: 0.402 N m.
    no_load_current : float
        Motor no-load current (A). Paper: 8 mA.
    armature_inductance : float
        Armature inductance (H). Paper: 0.12 uH.
    rotor_inertia : float
        Rotor inertia J_m (kg m^2). Assumed 1e-6.
    command_limit : float
        Command saturation u_max (V); V_a = supply_voltage / command_limit * sat(u). 5 V.
    gear_ratio : float
        Gear ratio N (1), the same at every joint. 100.
    gear_efficiency : float
        Gear efficiency :math:`\\eta` (1, dimensionless), in (0, 1], the same at every
        joint. The torque the motor delivers at the joint is :math:`\\eta N k i`; the
        motor still sees the full back-EMF :math:`k N \\dot q`. It is the forward-driving
        efficiency applied in both directions of power flow (also when the link drives the
        motor back). 1.0 (an ideal gear, the benchmark's): the model then multiplies by
        exactly 1, so every result is the same to the bit as without the parameter.
    base_inertia : float
        Inertia of the rotating base about z (kg m^2). 1e-3.
    shoulder_height : float
        Height of the shoulder above the base (m). 0.10.
    upper_arm_length, forearm_length, wrist_length : float
        Link lengths l2, l3, l4 (m). 0.25, 0.25, 0.10.
    upper_arm_mass, forearm_mass, wrist_mass : float
        Link masses m2, m3, m4 (kg). 0.40, 0.30, 0.10.
    payload : float
        Point mass at the tip (kg), in [0, 50]. 0 (no load); 2.0 is the maximum load.
    gravity : float
        Gravitational acceleration (m/s^2). 9.81.
    """

    supply_voltage: float = 6.0
    no_load_speed: float = 316.0
    stall_torque: float = 0.402
    no_load_current: float = 0.008
    armature_inductance: float = 0.12e-6
    rotor_inertia: float = 1.0e-6
    command_limit: float = U_MAX
    gear_ratio: float = 100.0
    gear_efficiency: float = 1.0
    base_inertia: float = 1.0e-3
    shoulder_height: float = 0.10
    upper_arm_length: float = 0.25
    upper_arm_mass: float = 0.40
    forearm_length: float = 0.25
    forearm_mass: float = 0.30
    wrist_length: float = 0.10
    wrist_mass: float = 0.10
    payload: float = 0.0
    gravity: float = 9.81

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            spec = _SPECS[field.name]
            value = getattr(self, field.name)
            try:
                if isinstance(value, (str, bytes, bool, np.bool_)):
                    raise TypeError  # "0.8" and True are not numbers (strict types)
                number = float(value)
            except (TypeError, ValueError):
                raise ValueError(
                    f"ArmParameters.{field.name} must be a number in {spec.range_text()} "
                    f"{spec.unit}, got {value!r}"
                ) from None
            if not spec.accepts(number):
                raise ValueError(
                    range_message(
                        f"ArmParameters.{field.name}",
                        value,
                        spec.range_text(),
                        spec.unit,
                        detail=f" ({spec.description})",
                    )  # fmt: skip
                )
            object.__setattr__(self, field.name, number)
        if self.no_load_current * self.supply_voltage >= self.stall_torque * self.no_load_speed:
            raise ValueError(
                "ArmParameters: the motor figures are inconsistent: the no-load input power "
                "supply_voltage*no_load_current must be below stall_torque*no_load_speed"
            )

    def to_vector(self) -> np.ndarray:
        """The parameters as a float vector in :data:`PARAMETER_NAMES` order."""
        return np.array([getattr(self, name) for name in PARAMETER_NAMES], dtype=float)

    @classmethod
    def from_vector(cls, vector: np.ndarray) -> ArmParameters:
        """Inverse of :meth:`to_vector`."""
        vector = np.asarray(vector, dtype=float).reshape(-1)
        if vector.size != len(PARAMETER_NAMES):
            raise ValueError(
                f"parameter vector must have {len(PARAMETER_NAMES)} entries "
                f"({', '.join(PARAMETER_NAMES)}), got {vector.size}"
            )
        return cls(**dict(zip(PARAMETER_NAMES, vector.tolist(), strict=True)))

    def replace(self, **changes: float) -> ArmParameters:
        """A copy with some fields changed (validated); unknown names are a ValueError."""
        unknown = sorted(set(changes) - set(PARAMETER_NAMES))
        if unknown:
            raise ValueError(choice_message("plant parameter(s)", unknown, PARAMETER_NAMES))
        return dataclasses.replace(self, **changes)
