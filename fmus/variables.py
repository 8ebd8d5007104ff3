"""The variable table of ``RobotArm4.fmu``: one list for the XML, the C header and the tests.

Every scalar of the plant FMU is one :class:`~nnpid_cosim.fmus.table.FmuVariable` in
:data:`VARIABLES`; :data:`TABLE` adds the model structure. From it come the FMI 2.0 and
FMI 3.0 ``modelDescription.xml`` (:mod:`~nnpid_cosim.fmus.xml2`,
:mod:`~nnpid_cosim.fmus.xml3`), the C header ``model_variables.h``
(:mod:`~nnpid_cosim.fmus.cheader`) and the expectations of the tests
(:func:`value_reference`, :data:`STATE_NAMES`, ...).

The plant parameters come from :data:`~nnpid_cosim.plants.parameters.PARAMETER_TABLE`
(same names, defaults, units and accepted ranges), so the FMU cannot drift from the
analytical plant.

Real slots (= FMI 2.0 value references) form contiguous blocks the C model file indexes:
inputs ``u`` and ``tau_d``; the continuous state ``x`` = [q, qd, i_state]; the current
output ``i``; the derivative ``dx``; the initial pose ``q0``; the plant parameter vector
``p`` in :data:`~nnpid_cosim.plants.parameters.PARAMETER_NAMES` order (the CasADi
functions' ``p`` argument). In FMI 3.0 each of ``u``, ``tau_d``, ``q``, ``qd``,
``i_state``, ``i``, their derivatives and ``q0`` is one array of dimension 4.

The output ``i`` is the armature current: the state ``i_state`` with ``model = full``
(and in Co-Simulation), the algebraic quasi-static current (V_a - k N qd)/R with
``model = quasi-static`` (Model Exchange), where ``i_state`` is not used and its
derivative is 0.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from functools import lru_cache

from nnpid_cosim.constants import STEP
from nnpid_cosim.plants.arm import shared_model
from nnpid_cosim.plants.parameters import N_JOINTS, PARAMETER_TABLE, Q0_HANGING

from .table import FmuVariable, ModelTable, assign_slots, real

__all__ = [
    "DEFAULT_STEP_SIZE",
    "DERIVATIVE_NAMES",
    "INPUT_NAMES",
    "JACOBIAN_KNOWNS",
    "JACOBIAN_UNKNOWNS",
    "MODEL_CODES",
    "MEASURED_NAMES",
    "MODEL_IDENTIFIER",
    "NEWTON_ITERATIONS",
    "OUTPUT_NAMES",
    "PARAMETER_VARIABLE_NAMES",
    "SCHEME_CODES",
    "STATE_NAMES",
    "TABLE",
    "VARIABLES",
    "block",
    "jacobians",
    "start_values",
    "table",
    "value_reference",
    "value_references",
    "variable",
]

MODEL_IDENTIFIER = "RobotArm4"
#: Communication step the FMU is tested with (s); also its DefaultExperiment stepSize.
DEFAULT_STEP_SIZE = STEP
#: Values of the Integer parameter ``scheme`` -> the scheme names of
#: :mod:`nnpid_cosim.plants.stepping`.
SCHEME_CODES = {1: "radau5", 2: "quasi-static"}
#: Values of the fixed Integer parameter ``model`` (Model Exchange) -> variant names.
MODEL_CODES = {1: "full", 2: "quasi-static"}
#: Default number of substeps per communication step (as :class:`ArmPlant`'s default).
DEFAULT_SUBSTEPS = 1
#: Default largest accepted Newton residual of a Radau substep (rad/s).
DEFAULT_NEWTON_TOLERANCE = 1e-6
#: Newton iterations of the generated Radau substep (as :class:`ArmPlant`'s default).
NEWTON_ITERATIONS = 3
#: Largest accepted value of ``substeps``.
MAX_SUBSTEPS = 100_000
#: Nominal values of the states (rad, rad/s, A): the scale of each for error control.
NOMINALS = {"q": 1.0, "qd": 1.0, "i_state": 10.0}

_JOINTS = ("base yaw", "shoulder pitch", "elbow pitch", "wrist pitch")


def _joint_names(base: str) -> list[str]:
    return [f"{base}[{j + 1}]" for j in range(N_JOINTS)]


def _integer(name: str, start: int, lower: int, upper: int, description: str, **kw) -> FmuVariable:
    fields = {"type": "Integer", "causality": "parameter", **kw}
    return FmuVariable(
        name=name,
        variability="fixed",
        initial="exact",
        start=start,
        unit=None,
        block=name,
        kind="PARAMETER",
        lower=lower,
        upper=upper,
        description=description,
        **fields,  # type: ignore[arg-type]
    )


def _rows() -> list[FmuVariable]:
    rows: list[FmuVariable] = []
    drive = (
        "saturated to +-command_limit inside the plant; armature voltage = "
        "supply_voltage/command_limit * sat(u)"
    )
    for j, name in enumerate(_joint_names("u")):
        text = f"drive command of joint {j + 1} ({_JOINTS[j]}); {drive}"
        rows.append(real(name, "input", "V", "u", "INPUT", text, start=0.0))
    for j, name in enumerate(_joint_names("tau_d")):
        text = f"external (disturbance) torque at joint {j + 1} ({_JOINTS[j]})"
        rows.append(real(name, "input", "N.m", "tau_d", "INPUT", text, start=0.0))
    states = [
        ("q", "output", "rad", "rad/s", "joint angle", "angular velocity"),
        ("qd", "output", "rad/s", "rad/s2", "joint angular velocity", "angular acceleration"),
        ("i_state", "local", "A", "A/s", "armature current state", "rate of the current state"),
    ]
    for base, causality, unit, _, text, _ in states:
        for j, name in enumerate(_joint_names(base)):
            description = (
                f"{text} of joint {j + 1} ({_JOINTS[j]}); a continuous state (initially: "
                "pose q0, at rest, no current)"
            )
            if base == "i_state":
                description += "; not used (derivative 0) in the quasi-static model"
            rows.append(
                real(name, causality, unit, "x", "STATE", description, nominal=NOMINALS[base])
            )
    for j, name in enumerate(_joint_names("i")):
        description = (
            f"armature current of the motor of joint {j + 1}: the state i_state (model = full, "
            "and Co-Simulation) or the quasi-static current (V_a - k N qd)/R (model = "
            "quasi-static)"
        )
        rows.append(real(name, "output", "A", "i", "OUTPUT", description))
    for base, _, _, unit, _, text in states:
        for j, name in enumerate(_joint_names(base)):
            description = f"{text} of joint {j + 1} (Model Exchange derivative)"
            rows.append(
                real(f"der({name})", "local", unit, "dx", "DERIVATIVE", description, state=name)
            )
    for j, name in enumerate(_joint_names("q0")):
        description = (
            f"initial angle of joint {j + 1}; default the benchmark's hanging pose "
            "(0, -90 deg, 0, 0)"
        )
        start = float(Q0_HANGING[j])
        rows.append(real(name, "parameter", "rad", "q0", "PARAMETER", description, start=start))
    for spec in PARAMETER_TABLE:
        description = f"{spec.description} ({spec.source}; accepted {spec.range_text()})"
        rows.append(
            real(
                spec.name,
                "parameter",
                spec.unit,
                "p",
                "PARAMETER",
                description,
                start=float(spec.default),
                lower=float(spec.lower),
                upper=None if math.isinf(spec.upper) else float(spec.upper),
                lower_open=spec.lower_open,
            )  # fmt: skip
        )
    rows.append(
        real(
            "newton_tolerance",
            "parameter",
            "rad/s",
            "newton_tolerance",
            "PARAMETER",
            f"largest accepted Newton residual of a Radau substep ({NEWTON_ITERATIONS} "
            "simplified-Newton iterations); above it the step fails with an error and leaves "
            "the state unchanged: use more substeps",
            start=DEFAULT_NEWTON_TOLERANCE,
            lower=0.0,
            lower_open=True,
        )  # fmt: skip
    )
    rows.append(
        real(
            "newton_residual",
            "local",
            "rad/s",
            "newton_residual",
            "LOCAL",
            "largest Newton residual of the last step (0 for the quasi-static scheme)",
            variability="discrete",
        )  # fmt: skip
    )
    rows.append(
        _integer(
            "scheme",
            1,
            1,
            len(SCHEME_CODES),
            "Co-Simulation stepping scheme: 1 = Radau IIA (order 5, L-stable) on the full "
            "model (default), 2 = quasi-static current + RK4 on the reduced model",
            choices=tuple(SCHEME_CODES.items()),
        )  # fmt: skip
    )
    rows.append(
        _integer(
            "substeps",
            DEFAULT_SUBSTEPS,
            1,
            MAX_SUBSTEPS,
            "equal internal substeps per communication step (inputs held)",
        )  # fmt: skip
    )
    rows.append(
        _integer(
            "model",
            1,
            1,
            len(MODEL_CODES),
            "Model Exchange model: 1 = full (default; 12 states, the current a state, stiff: "
            "electrical mode near -2.4e6 1/s), 2 = quasi-static (q and qd evolve, the current "
            "algebraic (V_a - k N qd)/R, not stiff; same error bound as the quasi-static "
            "Co-Simulation scheme)",
            choices=tuple(MODEL_CODES.items()),
        )  # fmt: skip
    )
    return rows


#: The FMU's scalars in FMI 2.0 ``<ModelVariables>`` order (index = position + 1).
VARIABLES: tuple[FmuVariable, ...] = assign_slots(_rows())
_BY_NAME = {v.name: v for v in VARIABLES}

STATE_NAMES = tuple(v.name for v in VARIABLES if v.kind == "STATE")
DERIVATIVE_NAMES = tuple(v.name for v in VARIABLES if v.kind == "DERIVATIVE")
INPUT_NAMES = tuple(v.name for v in VARIABLES if v.causality == "input")
OUTPUT_NAMES = tuple(v.name for v in VARIABLES if v.causality == "output")
PARAMETER_VARIABLE_NAMES = tuple(
    v.name for v in VARIABLES if v.causality in ("parameter", "structuralParameter")
)
#: What the Co-Simulation tests compare: q, qd and the current output i.
MEASURED_NAMES = (*_joint_names("q"), *_joint_names("qd"), *_joint_names("i"))


#: Rows and columns of the plant's Jacobian (:mod:`~nnpid_cosim.fmus.jacobians`): the
#: derivatives and the outputs, by the states and the inputs.
JACOBIAN_UNKNOWNS = (*DERIVATIVE_NAMES, *OUTPUT_NAMES)
JACOBIAN_KNOWNS = (*STATE_NAMES, *INPUT_NAMES)


@lru_cache(maxsize=1)
def jacobians():
    """The plant's two Jacobians (full and quasi-static model), built once."""
    from .jacobians import plant_jacobians

    return plant_jacobians(shared_model(), N_JOINTS)


@lru_cache(maxsize=1)
def _dependencies() -> tuple[dict[str, list[str]], dict[str, list[str]]]:
    """Structural dependencies (the Jacobians' sparsity): of each derivative, those of the
    full model joined with the quasi-static one's; of each output, the full model's."""
    from .jacobians import dependencies

    full, quasi_static = jacobians()
    both = dependencies((full, quasi_static), JACOBIAN_UNKNOWNS, JACOBIAN_KNOWNS)
    default = dependencies((full,), JACOBIAN_UNKNOWNS, JACOBIAN_KNOWNS)
    return (
        {name: both[name] for name in DERIVATIVE_NAMES},
        {name: default[name] for name in OUTPUT_NAMES},
    )


@lru_cache(maxsize=1)
def table() -> ModelTable:
    """The :class:`ModelTable` of ``RobotArm4.fmu`` (built on first use: it needs CasADi)."""
    # The structure of the default model (full, and Co-Simulation): the current output is
    # the state i_state, so no output depends on an input (the plant has no direct
    # feedthrough, and a controller with feedthrough closes the loop through it). With
    # model = quasi-static (Model Exchange) i also depends on u; FMI has one
    # <ModelStructure> for every value of the parameter.
    derivatives, output_dependencies = _dependencies()
    outputs: dict[str, list[str] | None] = dict(output_dependencies)
    initial: list[tuple[str, list[str] | None]] = []
    initial += [(name, [f"q0[{j + 1}]"]) for j, name in enumerate(_joint_names("q"))]
    initial += [(name, []) for name in (*_joint_names("qd"), *_joint_names("i_state"))]
    initial += [(name, None) for name in (*_joint_names("i"), *DERIVATIVE_NAMES)]
    descriptions = {
        "u": f"drive commands of joints 1-4 ({', '.join(_JOINTS)}); saturated to "
        "+-command_limit inside the plant",
        "tau_d": "external (disturbance) torques at joints 1-4",
        "q": "joint angles (continuous states; initially q0)",
        "qd": "joint angular velocities (continuous states; initially 0)",
        "i_state": "armature current states (initially 0; not used in the quasi-static model)",
        "i": "armature currents (the states, or the quasi-static currents)",
        "der(q)": "angular velocities (Model Exchange derivatives)",
        "der(qd)": "angular accelerations (Model Exchange derivatives)",
        "der(i_state)": "rates of the current states (Model Exchange derivatives)",
        "q0": "initial joint angles; default the hanging pose (0, -90 deg, 0, 0)",
    }
    return ModelTable(
        model_identifier=MODEL_IDENTIFIER,
        description="4-joint DC-motor robot arm (nnpid-cosim benchmark plant): Lagrangian arm "
        "with armature current as a state; Co-Simulation with an L-stable Radau IIA step, "
        "Model Exchange with the full stiff model or the quasi-static one",
        variables=VARIABLES,
        model_exchange=True,
        output_dependencies=outputs,
        derivative_dependencies=derivatives,
        initial_unknowns=tuple(initial),
        default_experiment=(0.0, 2.0, DEFAULT_STEP_SIZE),
        blocks_in_header=(
            "u",
            "tau_d",
            "i",
            "q0",
            "p",
            "newton_tolerance",
            "newton_residual",
            "scheme",
            "substeps",
            "model",
        ),  # fmt: skip
        c_constants={
            "N_JOINTS": N_JOINTS,
            **{f"SCHEME_{s.upper().replace('-', '_')}": c for c, s in SCHEME_CODES.items()},
            **{f"MODEL_{s.upper().replace('-', '_')}": c for c, s in MODEL_CODES.items()},
            **{f"P_{spec.name}": k for k, spec in enumerate(PARAMETER_TABLE)},
        },
        casadi_basename="arm_casadi",
        jacobian_unknowns=JACOBIAN_UNKNOWNS,
        jacobian_knowns=JACOBIAN_KNOWNS,
        array_descriptions=descriptions,
    )


#: Alias of :func:`table` for ``TABLE()`` call sites (the table needs CasADi, built lazily).
TABLE = table


def variable(name: str) -> FmuVariable:
    """The variable called ``name``; KeyError lists the accepted names."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(
            f"RobotArm4 has no variable {name!r}; variables: {', '.join(_BY_NAME)}"
        ) from None


def value_reference(name: str) -> int:
    """FMI 2.0 value reference of one variable."""
    return variable(name).value_reference


def value_references(names: Iterable[str]) -> list[int]:
    """FMI 2.0 value references of several variables, in order."""
    return [value_reference(n) for n in names]


def start_values() -> dict[str, float | int]:
    """Start values of every variable that has one (inputs and parameters)."""
    return {v.name: v.start for v in VARIABLES if v.start is not None}


def block(name: str) -> tuple[int, int]:
    """``(first value reference, length)`` of a contiguous block (``x``, ``p``, ...)."""
    return table().block(name)
