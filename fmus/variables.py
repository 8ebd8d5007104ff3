"""The FMU's variable table: one list that generates the XML, the C header and the tests.

Every variable of ``RobotArm4.fmu`` is one :class:`FmuVariable` in :data:`VARIABLES`. From
this table come

- ``modelDescription.xml`` (:func:`model_description_xml`): the variables with their value
  references, units (declared in ``<UnitDefinitions>``), start values and ranges, and the
  ``<ModelStructure>`` (1-based variable indices; the dependencies of the derivatives are
  the structural sparsity of the CasADi right-hand side);
- the C header ``RobotArm4_variables.h`` (:func:`c_header`) with the GUID, the value
  references, start values, ranges and names the glue code uses;
- the expectations of the tests (:func:`value_reference`, :data:`STATE_NAMES`, ...).

The plant parameters come from :data:`~nnpid_cosim.plants.parameters.PARAMETER_TABLE`
(same names, defaults, units and accepted ranges), so the FMU cannot drift from the
analytical plant.

Value references are assigned per type in table order. The Real variables form contiguous
blocks the glue code indexes directly: inputs ``u`` and ``tau_d``, the state ``x`` = [q, qd,
i] (the outputs), its derivative, the initial pose ``q0`` and the plant parameter vector
``p`` in :data:`~nnpid_cosim.plants.parameters.PARAMETER_NAMES` order (the CasADi
functions' ``p`` argument).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from xml.sax.saxutils import quoteattr

from nnpid_cosim.plants.arm import shared_model
from nnpid_cosim.plants.parameters import N_JOINTS, PARAMETER_TABLE, Q0_HANGING

__all__ = [
    "FmuVariable",
    "VARIABLES",
    "MODEL_IDENTIFIER",
    "MODEL_NAME",
    "SCHEME_CODES",
    "STATE_NAMES",
    "DERIVATIVE_NAMES",
    "INPUT_NAMES",
    "OUTPUT_NAMES",
    "PARAMETER_VARIABLE_NAMES",
    "UNITS",
    "DEFAULT_STEP_SIZE",
    "variable",
    "value_reference",
    "value_references",
    "start_values",
    "block",
    "model_description_xml",
    "c_header",
]

MODEL_IDENTIFIER = "RobotArm4"
MODEL_NAME = "RobotArm4"
#: Communication step the FMU is tested with (s); also its DefaultExperiment stepSize.
DEFAULT_STEP_SIZE = 1e-3
#: Values of the Integer parameter ``scheme`` -> the scheme names of
#: :mod:`nnpid_cosim.plants.stepping`.
SCHEME_CODES = {1: "radau5", 2: "quasi-static"}
#: Default number of substeps per communication step (as :class:`ArmPlant`'s default).
DEFAULT_SUBSTEPS = 1
#: Default largest accepted Newton residual of a Radau substep (rad/s).
DEFAULT_NEWTON_TOLERANCE = 1e-6
#: Newton iterations of the generated Radau substep (as :class:`ArmPlant`'s default).
NEWTON_ITERATIONS = 3
#: Largest accepted value of ``substeps``.
MAX_SUBSTEPS = 100_000

#: unit name -> SI base-unit exponents (kg, m, s, A, rad) of ``<UnitDefinitions>``.
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "A": {"A": 1},
    "A/s": {"A": 1, "s": -1},
    "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "m": {"m": 1},
    "m/s2": {"m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "s": {"s": 1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
}
#: Display units offered to tools (unit -> (display name, factor)).
_DISPLAY_UNITS = {"rad": ("deg", 180.0 / math.pi), "rad/s": ("rpm", 30.0 / math.pi)}

#: C kind codes of the Real variables (what may be set, and when).
_KINDS = ("INPUT", "STATE", "DERIVATIVE", "PARAMETER", "LOCAL")


@dataclass(frozen=True)
class FmuVariable:
    """One scalar variable of the FMU.

    Parameters
    ----------
    name : str
        Structured FMI name, e.g. ``u[1]`` or ``der(q[1])``.
    type : {"Real", "Integer", "Boolean"}
        FMI type.
    causality : str
        ``input``, ``output``, ``parameter`` or ``local``.
    variability : str
        ``continuous``, ``discrete`` or ``fixed``.
    initial : str or None
        ``exact`` or ``calculated`` (None for inputs).
    start : float or int or None
        Start value (None when ``initial="calculated"``).
    unit : str or None
        Unit name (a key of :data:`UNITS`).
    description : str
        What the variable is.
    block : str
        Name of the contiguous block of value references it belongs to (``u``, ``tau_d``,
        ``x``, ``dx``, ``q0``, ``p``, or its own name).
    kind : str
        C kind: INPUT, STATE, DERIVATIVE, PARAMETER or LOCAL.
    lower, upper : float or None
        Accepted range (checked by the FMU; written as ``min``/``max``).
    lower_open : bool
        Whether ``lower`` itself is refused (a length must be > 0).
    state : str or None
        For a derivative: the name of its state.
    value_reference : int
        Assigned by the table (per type, in table order).
    """

    name: str
    type: str
    causality: str
    variability: str
    initial: str | None
    start: float | int | None
    unit: str | None
    description: str
    block: str
    kind: str
    lower: float | None = None
    upper: float | None = None
    lower_open: bool = False
    state: str | None = None
    value_reference: int = -1

    @property
    def c_name(self) -> str:
        """C identifier part, e.g. ``u_1``, ``der_q_1``, ``payload``."""
        out = self.name.replace("der(", "der_").replace("[", "_").replace("]", "")
        return out.replace(")", "")

    def accepts(self, value: float) -> bool:
        """Whether the FMU accepts ``value`` for this variable (mirrors the C check)."""
        if not math.isfinite(value):
            return False
        if self.lower is not None:
            if value < self.lower or (self.lower_open and value == self.lower):
                return False
        return self.upper is None or value <= self.upper


def _joint_names(base: str) -> list[str]:
    return [f"{base}[{j + 1}]" for j in range(N_JOINTS)]


def _real(
    name: str, causality: str, unit: str, block: str, kind: str, description: str, **kw: object
) -> FmuVariable:
    """A Real variable with the usual variability/initial of its causality."""
    defaults: dict[str, object] = {
        "input": {"variability": "continuous", "initial": None},
        "output": {"variability": "continuous", "initial": "calculated"},
        "parameter": {"variability": "fixed", "initial": "exact"},
        "local": {"variability": "continuous", "initial": "calculated"},
    }[causality]
    fields = {"start": None, **defaults, **kw}
    return FmuVariable(
        name=name,
        type="Real",
        causality=causality,
        unit=unit,
        block=block,
        kind=kind,
        description=description,
        **fields,  # type: ignore[arg-type]
    )


def _table() -> tuple[FmuVariable, ...]:
    rows: list[FmuVariable] = []
    joints = ("base yaw", "shoulder pitch", "elbow pitch", "wrist pitch")
    drive = (
        "saturated to +-command_limit inside the plant; armature voltage = "
        "supply_voltage/command_limit * sat(u)"
    )
    for j, name in enumerate(_joint_names("u")):
        text = f"drive command of joint {j + 1} ({joints[j]}); {drive}"
        rows.append(_real(name, "input", "V", "u", "INPUT", text, start=0.0))
    for j, name in enumerate(_joint_names("tau_d")):
        text = f"external (disturbance) torque at joint {j + 1} ({joints[j]})"
        rows.append(_real(name, "input", "N.m", "tau_d", "INPUT", text, start=0.0))
    states = [
        ("q", "rad", "rad/s", "joint angle", "angular velocity"),
        ("qd", "rad/s", "rad/s2", "joint angular velocity", "angular acceleration"),
        ("i", "A", "A/s", "armature current of the motor", "rate of the armature current"),
    ]
    for base, unit, _, text, _ in states:
        for j, name in enumerate(_joint_names(base)):
            description = (
                f"{text} of joint {j + 1} ({joints[j]}); a continuous state (initially: "
                "pose q0, at rest, no current)"
            )
            rows.append(_real(name, "output", unit, "x", "STATE", description))
    for base, _, unit, _, text in states:
        for j, name in enumerate(_joint_names(base)):
            description = f"{text} of joint {j + 1} (Model Exchange derivative)"
            rows.append(
                _real(f"der({name})", "local", unit, "dx", "DERIVATIVE", description, state=name)
            )
    for j, name in enumerate(_joint_names("q0")):
        description = (
            f"initial angle of joint {j + 1}; default the benchmark's hanging pose "
            "(0, -90 deg, 0, 0)"
        )
        start = float(Q0_HANGING[j])
        rows.append(_real(name, "parameter", "rad", "q0", "PARAMETER", description, start=start))
    for spec in PARAMETER_TABLE:
        description = f"{spec.description} ({spec.source}; accepted {spec.range_text()})"
        rows.append(
            _real(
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
            )
        )
    rows.append(
        _real(
            "newton_tolerance",
            "parameter",
            "rad/s",
            "newton_tolerance",
            "PARAMETER",
            f"largest accepted Newton residual of a Radau substep ({NEWTON_ITERATIONS} "
            "simplified-Newton iterations); above it fmi2DoStep fails with fmi2Error and "
            "leaves the state unchanged: use more substeps",
            start=DEFAULT_NEWTON_TOLERANCE,
            lower=0.0,
            lower_open=True,
        )
    )
    rows.append(
        _real(
            "newton_residual",
            "local",
            "rad/s",
            "newton_residual",
            "LOCAL",
            "largest Newton residual of the last fmi2DoStep (0 for the quasi-static scheme)",
            variability="discrete",
        )
    )
    rows.append(
        FmuVariable(
            name="scheme",
            type="Integer",
            causality="parameter",
            variability="fixed",
            initial="exact",
            start=1,
            unit=None,
            block="scheme",
            kind="PARAMETER",
            lower=1,
            upper=len(SCHEME_CODES),
            description="Co-Simulation stepping scheme: 1 = Radau IIA (order 5, L-stable) on "
            "the full model (default), 2 = quasi-static current + RK4 on the reduced model",
        )
    )
    rows.append(
        FmuVariable(
            name="substeps",
            type="Integer",
            causality="parameter",
            variability="fixed",
            initial="exact",
            start=DEFAULT_SUBSTEPS,
            unit=None,
            block="substeps",
            kind="PARAMETER",
            lower=1,
            upper=MAX_SUBSTEPS,
            description="equal internal substeps per fmi2DoStep (inputs held)",
        )
    )
    counters: dict[str, int] = {}
    out = []
    for row in rows:
        vr = counters.get(row.type, 0)
        counters[row.type] = vr + 1
        out.append(dataclasses.replace(row, value_reference=vr))
    return tuple(out)


#: The FMU's variables in ``<ModelVariables>`` order (index = position + 1).
VARIABLES: tuple[FmuVariable, ...] = _table()
_BY_NAME = {v.name: v for v in VARIABLES}

STATE_NAMES = tuple(v.name for v in VARIABLES if v.kind == "STATE")
DERIVATIVE_NAMES = tuple(v.name for v in VARIABLES if v.kind == "DERIVATIVE")
INPUT_NAMES = tuple(v.name for v in VARIABLES if v.causality == "input")
OUTPUT_NAMES = tuple(v.name for v in VARIABLES if v.causality == "output")
PARAMETER_VARIABLE_NAMES = tuple(v.name for v in VARIABLES if v.causality == "parameter")


def variable(name: str) -> FmuVariable:
    """The variable called ``name``; KeyError lists the accepted names."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(
            f"RobotArm4 has no variable {name!r}; variables: {', '.join(_BY_NAME)}"
        ) from None


def value_reference(name: str) -> int:
    """Value reference of one variable."""
    return variable(name).value_reference


def value_references(names: Iterable[str]) -> list[int]:
    """Value references of several variables, in order."""
    return [value_reference(n) for n in names]


def start_values() -> dict[str, float | int]:
    """Start values of every variable that has one (inputs and parameters)."""
    return {v.name: v.start for v in VARIABLES if v.start is not None}


def block(name: str) -> tuple[int, int]:
    """``(first value reference, length)`` of a contiguous block (``x``, ``p``, ...)."""
    members = [v for v in VARIABLES if v.block == name]
    if not members:
        raise KeyError(f"no variable block {name!r}")
    first = members[0].value_reference
    refs = [v.value_reference for v in members]
    if refs != list(range(first, first + len(refs))) or len({v.type for v in members}) != 1:
        raise AssertionError(f"variable block {name!r} is not contiguous")  # table bug
    return first, len(refs)


def _index(name: str) -> int:
    return VARIABLES.index(_BY_NAME[name]) + 1


@lru_cache(maxsize=1)
def _derivative_dependencies() -> dict[str, list[str]]:
    """Structural dependencies of each derivative on states and inputs (CasADi sparsity)."""
    rhs = shared_model().rhs
    deps: dict[str, list[str]] = {}
    for iind, names in ((0, STATE_NAMES), (1, _joint_names("u")), (2, _joint_names("tau_d"))):
        sparsity = rhs.jac_sparsity(0, iind)
        for row, col in zip(*sparsity.get_triplet(), strict=True):
            deps.setdefault(DERIVATIVE_NAMES[row], []).append(names[col])
    return deps


def _fmt(value: float | int) -> str:
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def _unit_definitions() -> list[str]:
    used = sorted({v.unit for v in VARIABLES if v.unit is not None})
    lines = ["  <UnitDefinitions>"]
    for name in used:
        exps = " ".join(f'{k}="{e}"' for k, e in UNITS[name].items())
        lines.append(f"    <Unit name={quoteattr(name)}>")
        lines.append(f"      <BaseUnit {exps}/>" if exps else "      <BaseUnit/>")
        if name in _DISPLAY_UNITS:
            display, factor = _DISPLAY_UNITS[name]
            lines.append(f'      <DisplayUnit name="{display}" factor="{factor!r}"/>')
        lines.append("    </Unit>")
    lines.append("  </UnitDefinitions>")
    return lines


def _scalar_variable(v: FmuVariable) -> list[str]:
    attrs = [
        f"name={quoteattr(v.name)}",
        f'valueReference="{v.value_reference}"',
        f"description={quoteattr(v.description)}",
        f'causality="{v.causality}"',
        f'variability="{v.variability}"',
    ]
    if v.initial is not None:
        attrs.append(f'initial="{v.initial}"')
    type_attrs = []
    if v.type == "Real" and v.unit is not None:
        type_attrs.append(f"unit={quoteattr(v.unit)}")
    if v.kind == "DERIVATIVE":
        type_attrs.append(f'derivative="{_index(v.state)}"')
    if v.lower is not None:
        type_attrs.append(f'min="{_fmt(v.lower)}"')
    if v.upper is not None:
        type_attrs.append(f'max="{_fmt(v.upper)}"')
    if v.start is not None:
        type_attrs.append(f'start="{_fmt(v.start)}"')
    index = _index(v.name)
    return [
        f"    <!-- index {index} -->",
        f"    <ScalarVariable {' '.join(attrs)}>",
        f"      <{v.type} {' '.join(type_attrs)}/>".replace(" />", "/>"),
        "    </ScalarVariable>",
    ]


def _unknown(name: str, deps: list[str] | None) -> str:
    if deps is None:
        return f'      <Unknown index="{_index(name)}"/>'
    dep_text = " ".join(str(i) for i in sorted(_index(d) for d in deps))
    return f'      <Unknown index="{_index(name)}" dependencies="{dep_text}"/>'


def model_description_xml(guid: str, source_files: Iterable[str], generation_tool: str) -> str:
    """The complete ``modelDescription.xml`` (FMI 2.0, ME and CS in one file).

    Parameters
    ----------
    guid : str
        The FMU's GUID (also compiled into the binary).
    source_files : iterable of str
        C files under ``sources/`` to compile (``<SourceFiles>`` of both interfaces).
    generation_tool : str
        Text of the ``generationTool`` attribute.
    """
    files = [f'        <File name="{name}"/>' for name in source_files]
    common_caps = 'canGetAndSetFMUstate="true" canSerializeFMUstate="true"'
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="2.0"',
        f'  modelName="{MODEL_NAME}"',
        f'  guid="{guid}"',
        '  description="4-joint DC-motor robot arm (nnpid-cosim benchmark plant): Lagrangian '
        "arm with armature current as a state; Co-Simulation with an L-stable Radau IIA step, "
        'Model Exchange with the full stiff model"',
        f"  generationTool={quoteattr(generation_tool)}",
        '  variableNamingConvention="structured"',
        '  numberOfEventIndicators="0">',
        "",
        f'  <ModelExchange modelIdentifier="{MODEL_IDENTIFIER}" '
        f'completedIntegratorStepNotNeeded="true" {common_caps}>',
        "    <SourceFiles>",
        *files,
        "    </SourceFiles>",
        "  </ModelExchange>",
        "",
        f'  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" '
        'canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" '
        f'maxOutputDerivativeOrder="0" {common_caps}>',
        "    <SourceFiles>",
        *files,
        "    </SourceFiles>",
        "  </CoSimulation>",
        "",
        *_unit_definitions(),
        "",
        "  <LogCategories>",
        '    <Category name="logStatusError" description="errors (always reported)"/>',
        '    <Category name="logStatusWarning" description="warnings (always reported)"/>',
        '    <Category name="logCalls" description="trace of the FMI calls (debug logging)"/>',
        "  </LogCategories>",
        "",
        f'  <DefaultExperiment startTime="0" stopTime="2" stepSize="{DEFAULT_STEP_SIZE!r}"/>',
        "",
        "  <ModelVariables>",
    ]
    for v in VARIABLES:
        lines += _scalar_variable(v)
    lines.append("  </ModelVariables>")
    deps = _derivative_dependencies()
    lines += ["", "  <ModelStructure>", "    <Outputs>"]
    lines += [_unknown(name, [name]) for name in OUTPUT_NAMES]
    lines += ["    </Outputs>", "    <Derivatives>"]
    lines += [_unknown(name, deps.get(name, [])) for name in DERIVATIVE_NAMES]
    lines += ["    </Derivatives>", "    <InitialUnknowns>"]
    initial = []
    for name in OUTPUT_NAMES:  # the states: q from q0, qd and i zero
        initial.append((name, [f"q0{name[1:]}"] if name.startswith("q[") else []))
    initial += [(name, None) for name in DERIVATIVE_NAMES]  # depend on every known
    initial.sort(key=lambda item: _index(item[0]))
    lines += [_unknown(name, d) for name, d in initial]
    lines += ["    </InitialUnknowns>", "  </ModelStructure>", "", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def _c_double(value: float) -> str:
    if math.isinf(value):
        return "HUGE_VAL" if value > 0 else "-HUGE_VAL"
    return repr(float(value))


def c_header(guid: str) -> str:
    """The generated C header ``RobotArm4_variables.h`` included by the glue code.

    Parameters
    ----------
    guid : str
        The FMU's GUID.

    Notes
    -----
    Macros (value references, counts, GUID) are always visible; the tables (start values,
    ranges, names) are defined only where ``RA4_DEFINE_TABLES`` is defined (the glue), so
    a host program can include the header without unused-variable warnings.
    """
    reals = [v for v in VARIABLES if v.type == "Real"]
    ints = [v for v in VARIABLES if v.type == "Integer"]
    bools = [v for v in VARIABLES if v.type == "Boolean"]
    x0, nx = block("x")
    p0, n_p = block("p")
    lines = [
        "/* RobotArm4_variables.h: generated by nnpid_cosim.fmus.variables; do not edit. */",
        "#ifndef ROBOTARM4_VARIABLES_H",
        "#define ROBOTARM4_VARIABLES_H",
        "",
        f'#define RA4_GUID "{guid}"',
        f'#define RA4_MODEL_IDENTIFIER "{MODEL_IDENTIFIER}"',
        f"#define RA4_N_JOINTS {N_JOINTS}",
        f"#define RA4_N_STATES {nx}",
        f"#define RA4_N_PARAMETERS {n_p}",
        f"#define RA4_N_REAL {len(reals)}",
        f"#define RA4_N_INTEGER {len(ints)}",
        f"#define RA4_N_BOOLEAN {len(bools)}",
        "",
        "/* first value reference of each contiguous Real block */",
    ]
    for name in ("u", "tau_d", "x", "dx", "q0", "p", "newton_tolerance", "newton_residual"):
        first, length = block(name)
        lines.append(f"#define RA4_VR_{name.upper()} {first} /* {length} */")
    lines += ["", "/* Integer value references */"]
    for name in ("scheme", "substeps"):
        lines.append(f"#define RA4_VR_{name.upper()} {block(name)[0]}")
    lines += ["", "/* scheme codes */"]
    for code, scheme in SCHEME_CODES.items():
        lines.append(f"#define RA4_SCHEME_{scheme.upper().replace('-', '_')} {code}")
    lines += ["", "/* one macro per variable: RA4_<TYPE>_<name> = value reference */"]
    for v in VARIABLES:
        lines.append(f"#define RA4_{v.type.upper()}_{v.c_name} {v.value_reference}")
    lines += ["", "/* index of each plant parameter in p (PARAMETER_NAMES order) */"]
    for k, spec in enumerate(PARAMETER_TABLE):
        lines.append(f"#define RA4_P_{spec.name} {k}")
        assert _BY_NAME[spec.name].value_reference == p0 + k
    lines += ["", "/* kinds of Real variables */"]
    lines += [f"#define RA4_KIND_{kind} {k}" for k, kind in enumerate(_KINDS)]
    lines += ["", "#ifdef RA4_DEFINE_TABLES", "#include <math.h>", ""]

    def table(ctype: str, name: str, values: list[str]) -> None:
        lines.append(f"static const {ctype} {name}[] = {{")
        lines.extend(f"    {value}," for value in values)
        lines.append("};")

    def lower(v: FmuVariable) -> str:
        return _c_double(-math.inf if v.lower is None else v.lower)

    def upper(v: FmuVariable) -> str:
        return _c_double(math.inf if v.upper is None else v.upper)

    table("char *const", "RA4_REAL_NAME", [f'"{v.name}"' for v in reals])
    table("char *const", "RA4_REAL_UNIT", [f'"{v.unit or ""}"' for v in reals])
    table("int", "RA4_REAL_KIND", [f"RA4_KIND_{v.kind}" for v in reals])
    table("double", "RA4_REAL_START", [_c_double(v.start or 0.0) for v in reals])
    table("double", "RA4_REAL_MIN", [lower(v) for v in reals])
    table("double", "RA4_REAL_MAX", [upper(v) for v in reals])
    table("int", "RA4_REAL_MIN_OPEN", [str(int(v.lower_open)) for v in reals])
    table("char *const", "RA4_INTEGER_NAME", [f'"{v.name}"' for v in ints])
    table("int", "RA4_INTEGER_START", [str(int(v.start or 0)) for v in ints])
    table("int", "RA4_INTEGER_MIN", [str(int(v.lower)) for v in ints])
    table("int", "RA4_INTEGER_MAX", [str(int(v.upper)) for v in ints])
    lines += ["", "#endif /* RA4_DEFINE_TABLES */", "", "#endif /* ROBOTARM4_VARIABLES_H */", ""]
    return "\n".join(lines)
