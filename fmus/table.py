"""A generic FMU variable table: the one source of an FMU's XML, C header and test expectations.

An FMU made by this package is a :class:`ModelTable` (its variables, model structure and
capabilities), some CasADi functions compiled to C, a small hand-written model file in C and
the shared FMI glue (``c/glue_core.c`` with ``c/fmi2_glue.c`` or ``c/fmi3_glue.c``). This is
the pattern of the Modelica Reference-FMUs: one small model over shared glue.

Every scalar is one :class:`FmuVariable`. Its *slot* is its index among the scalars of its
storage class (Real, or Integer for Integer and Enumeration variables); the FMI 2.0 value
reference is the slot. In FMI 3.0, scalars that share an ``array`` name (``q[1]`` ..
``q[4]``) form one array variable ``q`` with one value reference; value reference 0 is the
independent variable ``time`` and the others follow in table order
(:meth:`ModelTable.fmi3_variables`).

The XML writers are :mod:`~nnpid_cosim.fmus.xml2` and :mod:`~nnpid_cosim.fmus.xml3`, the C
header writer :mod:`~nnpid_cosim.fmus.cheader`.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

__all__ = [
    "C_KINDS",
    "Fmi3Variable",
    "FmuVariable",
    "ModelTable",
    "UNITS",
    "DISPLAY_UNITS",
    "assign_slots",
    "real",
]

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
    "1/s": {"s": -1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "V/rad": {"kg": 1, "m": 2, "s": -3, "A": -1, "rad": -1},
    "V.s/rad": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
    "V/(rad.s)": {"kg": 1, "m": 2, "s": -4, "A": -1, "rad": -1},
    "V2": {"kg": 2, "m": 4, "s": -6, "A": -2},
    "rad/V": {"kg": -1, "m": -2, "s": 3, "A": 1, "rad": 1},
    "rad.s": {"rad": 1, "s": 1},
}
#: Display units offered to tools (unit -> (display name, factor)).
DISPLAY_UNITS = {"rad": ("deg", 180.0 / math.pi), "rad/s": ("rpm", 30.0 / math.pi)}

#: C kind codes of the Real variables (what may be set, and when).
C_KINDS = ("INPUT", "STATE", "DERIVATIVE", "PARAMETER", "OUTPUT", "LOCAL")

_ARRAY_NAME = re.compile(r"^(?P<base>.+)\[(?P<index>\d+)\]$")


@dataclass(frozen=True)
class FmuVariable:
    """One scalar variable of an FMU.

    Parameters
    ----------
    name : str
        Structured FMI 2.0 name, e.g. ``u[1]`` or ``der(q[1])``.
    type : {"Real", "Integer", "Enumeration"}
        FMI 2.0 type (FMI 3.0: Float64, Int64, Enumeration).
    causality : str
        ``input``, ``output``, ``parameter``, ``structuralParameter`` or ``local``
        (FMI 2.0 writes a structural parameter as a ``parameter``).
    variability : str
        ``continuous``, ``discrete``, ``tunable`` or ``fixed``.
    initial : str or None
        ``exact`` or ``calculated`` (None for inputs).
    start : float or int or None
        Start value (None when ``initial="calculated"``).
    unit : str or None
        Unit name (a key of :data:`UNITS`).
    description : str
        What the variable is.
    block : str
        Name of the contiguous block of slots it belongs to (the C code indexes blocks).
    kind : str
        C kind, one of :data:`C_KINDS`.
    lower, upper : float or None
        Accepted range (checked by the FMU; written as ``min``/``max``).
    lower_open, upper_open : bool
        Whether ``lower`` (``upper``) itself is refused (a length must be > 0).
    state : str or None
        For a derivative: the name of its state.
    nominal : float or None
        Nominal value (written for states).
    declared_type : str or None
        For an Enumeration: the name of its type in :attr:`ModelTable.enumerations`.
    choices : tuple of (int, str), or None
        For an Integer parameter that selects a variant: each accepted value and its
        meaning (``((1, "full"), (2, "quasi-static"))``), named in the FMU's message when a
        value is refused.
    array : str or None
        FMI 3.0 array name (default: ``base`` of a name ``base[k]``; ``der(q)`` for
        ``der(q[k])``).
    slot : int
        Index among the scalars of its storage class, assigned by :func:`assign_slots`;
        also the FMI 2.0 value reference.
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
    upper_open: bool = False
    state: str | None = None
    nominal: float | None = None
    declared_type: str | None = None
    choices: tuple[tuple[int, str], ...] | None = None
    array: str | None = None
    slot: int = -1

    @property
    def value_reference(self) -> int:
        """FMI 2.0 value reference (= :attr:`slot`)."""
        return self.slot

    @property
    def storage(self) -> str:
        """``"Real"`` or ``"Integer"`` (Enumerations are stored and set as integers)."""
        return "Real" if self.type == "Real" else "Integer"

    @property
    def c_name(self) -> str:
        """C identifier part, e.g. ``u_1``, ``der_q_1``, ``payload``, ``arm_q_1``."""
        out = self.name.replace("der(", "der_").replace("[", "_").replace("]", "")
        return re.sub(r"\W", "_", out.replace(")", ""), flags=re.ASCII)  # "arm.q_1": arm_q_1

    def accepts(self, value: float) -> bool:
        """Whether the FMU accepts ``value`` for this variable (mirrors the C check)."""
        if not math.isfinite(value):
            return False
        if self.lower is not None:
            if value < self.lower or (self.lower_open and value == self.lower):
                return False
        if self.upper is None:
            return True
        return value < self.upper if self.upper_open else value <= self.upper


def real(
    name: str,
    causality: str,
    unit: str | None,
    block: str,
    kind: str,
    description: str,
    **kw: object,
) -> FmuVariable:
    """A Real variable with the usual variability and initial of its causality."""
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


def _array_name(v: FmuVariable) -> str:
    if v.array is not None:
        return v.array
    name = v.name
    if name.startswith("der(") and name.endswith(")"):
        inner = _ARRAY_NAME.match(name[4:-1])
        return f"der({inner['base']})" if inner else name
    match = _ARRAY_NAME.match(name)
    return match["base"] if match else name


def assign_slots(rows: Iterable[FmuVariable]) -> tuple[FmuVariable, ...]:
    """The rows with slots (per storage class, in table order) and array names filled in."""
    counters: dict[str, int] = {}
    out = []
    for row in rows:
        slot = counters.get(row.storage, 0)
        counters[row.storage] = slot + 1
        out.append(dataclasses.replace(row, slot=slot, array=_array_name(row)))
    return tuple(out)


@dataclass(frozen=True)
class Fmi3Variable:
    """One FMI 3.0 variable: a scalar or an array of consecutive scalars of the table."""

    name: str
    value_reference: int
    members: tuple[FmuVariable, ...]

    @property
    def first(self) -> FmuVariable:
        """The first scalar (its attributes are the array's)."""
        return self.members[0]

    @property
    def is_array(self) -> bool:
        """Whether the variable is written with a ``<Dimension>``."""
        return self.name != self.first.name


@dataclass(frozen=True)
class ModelTable:
    """Everything the XML writers and the C header need to know about one FMU.

    Attributes
    ----------
    model_identifier : str
        ``modelIdentifier`` (also the binary's name and ``modelName``).
    description : str
        ``description`` of the model.
    variables : tuple of FmuVariable
        The scalars, with slots (:func:`assign_slots`).
    model_exchange : bool
        Whether the FMU offers Model Exchange (Co-Simulation is always offered).
    output_dependencies : mapping
        Output name -> names it depends on (None: on every known).
    derivative_dependencies : mapping
        Derivative name -> names it depends on.
    initial_unknowns : tuple
        ``(name, dependencies or None)`` of the FMI 2.0 ``<InitialUnknowns>``.
    enumerations : mapping
        Enumeration type name -> ``((item, value, description), ...)``.
    default_experiment : tuple
        ``(startTime, stopTime, stepSize)`` (s).
    can_handle_variable_step : bool
        ``canHandleVariableCommunicationStepSize``.
    log_categories : tuple
        ``(name, description)`` of the log categories.
    blocks_in_header : tuple of str
        Blocks whose first slot the header names (``M_VR_<BLOCK>``).
    c_constants : mapping
        Model-specific integer macros of the header (``M_<NAME>``).
    c_tables : mapping
        Model-specific constant arrays of the header (``static const double M_<NAME>[]``).
    c_strings : mapping
        Model-specific constant string arrays of the header (``M_<NAME>[]``, for messages).
    casadi_basename : str
        Base name of the CasADi-generated ``.c``/``.h`` the model file calls.
    workspace : tuple of int
        CasADi scratch sizes ``(sz_arg, sz_res, sz_iw, sz_w)`` (max over the functions).
    n_internal : int
        Length of the model's internal state (not a variable; saved with the FMU state).
    array_descriptions : mapping
        FMI 3.0 description of each array (default: the elements' text, if they share it,
        else the first element's with "joint 1" made "joints 1-n"; see
        :meth:`fmi3_description`).
    jacobian_unknowns, jacobian_knowns : tuple of str
        The rows and columns of the model's CasADi Jacobian ``d unknowns / d knowns`` (the
        model file's ``model_jacobian``, a dense column-major matrix): with them the FMU
        provides directional derivatives (``providesDirectionalDerivative`` in FMI 2.0,
        ``providesDirectionalDerivatives`` in FMI 3.0); empty: it does not.
    fmi3_scalars : bool
        Whether the FMI 3.0 view keeps every scalar a variable of its own, with the FMI 2.0
        name (``u[1]`` .. ``u[4]``) instead of grouping arrays (``build-fmu --scalars``):
        for importers that handle only scalar FMI 3.0 variables.
    """

    model_identifier: str
    description: str
    variables: tuple[FmuVariable, ...]
    model_exchange: bool
    output_dependencies: Mapping[str, list[str] | None]
    derivative_dependencies: Mapping[str, list[str] | None]
    initial_unknowns: tuple[tuple[str, list[str] | None], ...]
    default_experiment: tuple[float, float, float]
    enumerations: Mapping[str, tuple[tuple[str, int, str], ...]] = field(default_factory=dict)
    can_handle_variable_step: bool = True
    log_categories: tuple[tuple[str, str], ...] = (
        ("logStatusError", "errors (always reported)"),
        ("logStatusWarning", "warnings (always reported)"),
        ("logCalls", "trace of the FMI calls (debug logging)"),
    )
    blocks_in_header: tuple[str, ...] = ()
    c_constants: Mapping[str, int] = field(default_factory=dict)
    c_tables: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    c_strings: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    casadi_basename: str = "model_casadi"
    workspace: tuple[int, int, int, int] = (1, 1, 1, 1)
    n_internal: int = 0
    array_descriptions: Mapping[str, str] = field(default_factory=dict)
    jacobian_unknowns: tuple[str, ...] = ()
    jacobian_knowns: tuple[str, ...] = ()
    fmi3_scalars: bool = False

    @property
    def provides_directional_derivatives(self) -> bool:
        """Whether the FMU has a Jacobian (:attr:`jacobian_unknowns`)."""
        return bool(self.jacobian_unknowns and self.jacobian_knowns)

    # ------------------------------------------------------------------ lookups

    def variable(self, name: str) -> FmuVariable:
        """The scalar called ``name``; KeyError lists the accepted names."""
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(
            f"{self.model_identifier} has no variable {name!r}; variables: "
            + ", ".join(v.name for v in self.variables)
        )

    def index(self, name: str) -> int:
        """1-based index of a scalar in ``<ModelVariables>`` (FMI 2.0)."""
        return self.variables.index(self.variable(name)) + 1

    def names(self, **match: str) -> tuple[str, ...]:
        """Names of the scalars whose attributes equal ``match`` (e.g. ``kind="STATE"``)."""
        return tuple(
            v.name
            for v in self.variables
            if all(getattr(v, key) == value for key, value in match.items())
        )

    def block(self, name: str) -> tuple[int, int]:
        """``(first slot, length)`` of a contiguous block; checks it is contiguous."""
        members = [v for v in self.variables if v.block == name]
        if not members:
            raise KeyError(f"{self.model_identifier} has no variable block {name!r}")
        first = members[0].slot
        slots = [v.slot for v in members]
        if slots != list(range(first, first + len(slots))) or len({v.storage for v in members}) > 1:
            raise AssertionError(f"variable block {name!r} is not contiguous")  # table bug
        return first, len(slots)

    def start_values(self) -> dict[str, float | int]:
        """Start values of every scalar that has one (inputs and parameters)."""
        return {v.name: v.start for v in self.variables if v.start is not None}

    # ------------------------------------------------------------------ FMI 3.0 view

    def fmi3_variables(self) -> tuple[Fmi3Variable, ...]:
        """The FMI 3.0 variables (arrays grouped), value references from 1 in table order."""
        groups: dict[str, list[FmuVariable]] = {}
        for v in self.variables:
            key = v.name if self.fmi3_scalars else (v.array or v.name)
            groups.setdefault(key, []).append(v)
        out = []
        for vr, (name, members) in enumerate(groups.items(), start=1):
            slots = [m.slot for m in members]
            if slots != list(range(slots[0], slots[0] + len(slots))):
                raise AssertionError(f"array {name!r} is not contiguous")  # table bug
            if len({(m.storage, m.causality, m.kind) for m in members}) != 1:
                raise AssertionError(f"array {name!r} mixes kinds")  # table bug
            out.append(Fmi3Variable(name, vr, tuple(members)))
        return tuple(out)

    def fmi3_description(self, var: Fmi3Variable) -> str:
        """The FMI 3.0 description of ``var``: a scalar's own text; for an array, the text
        of :attr:`array_descriptions`, else the text its elements share, else the elements'
        text with their joint made "joints 1-n" (``"gain of joint 2"`` -> ``"gain of joints
        1-4"``), which must then be the same for every element."""
        if not var.is_array:
            return var.first.description
        if var.name in self.array_descriptions:
            return self.array_descriptions[var.name]
        n = len(var.members)
        texts = {
            re.sub(rf"\bjoint {k}\b", f"joints 1-{n}", m.description)
            for k, m in enumerate(var.members, start=1)
        }
        if len(texts) != 1:  # a table bug: say what the array is
            raise AssertionError(f"array {var.name!r} needs an entry in array_descriptions")
        return texts.pop()

    def fmi3_value_reference(self, name: str) -> int:
        """FMI 3.0 value reference of an array or scalar name (``q``, ``payload``)."""
        for v in self.fmi3_variables():
            if v.name == name:
                return v.value_reference
        raise KeyError(f"{self.model_identifier} (FMI 3.0) has no variable {name!r}")

    def fmi3_of(self, scalar: str) -> Fmi3Variable:
        """The FMI 3.0 variable that holds the scalar ``scalar``."""
        v = self.variable(scalar)
        for var in self.fmi3_variables():
            if v in var.members:
                return var
        raise KeyError(scalar)  # unreachable: every scalar is in one group
