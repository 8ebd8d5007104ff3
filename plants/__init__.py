"""The benchmark plant: the paper's DC motor and a 4-DOF arm, analytically.

- :mod:`~nnpid_cosim.plants.parameters`: the parameter table (single source of truth);
- :mod:`~nnpid_cosim.plants.motor`: motor constants from the paper's five figures;
- :mod:`~nnpid_cosim.plants.arm`: the Lagrangian model in CasADi;
- :mod:`~nnpid_cosim.plants.stepping`: stiff-safe steps as CasADi functions;
- :mod:`~nnpid_cosim.plants.plant`: the numeric stepper :class:`ArmPlant`;
- :mod:`~nnpid_cosim.plants.linear`: python-control models and exact linearisation.
"""

from .arm import N_STATES, STATE_NAMES, ArmModel
from .motor import MotorConstants, motor_constants, motor_figures
from .parameters import (
    N_JOINTS,
    PARAMETER_NAMES,
    PARAMETER_TABLE,
    Q0_HANGING,
    Q_REF,
    ArmParameters,
    ParameterSpec,
)
from .plant import ArmPlant, NewtonConvergenceError, NonFiniteInputError
from .stepping import SCHEMES, step_function

__all__ = [
    "ArmModel",
    "ArmParameters",
    "ArmPlant",
    "MotorConstants",
    "N_JOINTS",
    "N_STATES",
    "NewtonConvergenceError",
    "NonFiniteInputError",
    "PARAMETER_NAMES",
    "PARAMETER_TABLE",
    "ParameterSpec",
    "Q0_HANGING",
    "Q_REF",
    "SCHEMES",
    "STATE_NAMES",
    "motor_constants",
    "motor_figures",
    "step_function",
]
