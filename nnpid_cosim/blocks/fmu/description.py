"""Model-description mapping: which FMU variables become which block ports.

Every input and output variable of a type that carries a number becomes (part of) a port:

=========================================  ===========  =====================================
FMI type                                   port kind    crossing to and from a float signal
=========================================  ===========  =====================================
Real (2.0); Float64, Float32 (3.0)         ``real``     as is (Float32 rounds to single)
Integer, Enumeration (2.0);                ``integer``  exact: an input must be a whole number
Int8..Int64, UInt8..UInt64, Enumeration               in the type's range, an output beyond
(3.0)                                                  2**53 in magnitude is refused
Boolean                                    ``boolean``  0.0 / 1.0; an input must be 0 or 1
=========================================  ===========  =====================================

Ports: FMI 2.0 structured names ``u[1]..u[n]`` (1-based, contiguous, one type) become one
port ``u`` of width n; an FMI 3.0 array variable (``<Dimension>``) becomes one port whose
width is the product of its dimensions (row-major order, as FMI 3.0 serialises arrays; a
dimension given by a structural parameter takes that parameter's value). String and Binary
variables and FMI 3.0 clocks have no port: :func:`unmapped_variables` lists them.
"""

from __future__ import annotations

import collections
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from ...element_names import split_element

__all__ = [
    "FMUPort",
    "KIND_OF_TYPE",
    "UNMAPPED_TYPES",
    "array_width",
    "group_ports",
    "feedthrough_outputs",
    "has_feedthrough",
    "unit_of",
    "unmapped_variables",
]


#: Port kind of every FMI variable type that becomes a port.
KIND_OF_TYPE = {
    "Real": "real",
    "Float64": "real",
    "Float32": "real",
    "Integer": "integer",
    "Enumeration": "integer",
    "Int8": "integer",
    "UInt8": "integer",
    "Int16": "integer",
    "UInt16": "integer",
    "Int32": "integer",
    "UInt32": "integer",
    "Int64": "integer",
    "UInt64": "integer",
    "Boolean": "boolean",
}
#: Variable types that have no port (listed by the block, never dropped in silence).
UNMAPPED_TYPES = ("String", "Binary", "Clock")


@dataclass(frozen=True)
class FMUPort:
    """How a block port maps onto FMU variables.

    Attributes
    ----------
    name : str
        The port name.
    variables : tuple of str
        The FMU variables in element order (``("u[1]", "u[2]")`` for an FMI 2.0 vector, the
        one array variable ``("u",)`` for an FMI 3.0 array).
    value_references : tuple of int
        Their value references, in the same order.
    unit : str
        Unit of every element (``"1"`` when the FMU declares none).
    description : str
        The first variable's description.
    type : str
        The FMI type (``"Real"``, ``"Float64"``, ``"Int32"``, ``"Boolean"``, ...).
    width : int
        Number of scalar values carried (the port width).
    variability : str
        The first variable's variability (``"continuous"`` or ``"discrete"``, ...).
    """

    name: str
    variables: tuple[str, ...]
    value_references: tuple[int, ...]
    unit: str
    description: str
    type: str = "Real"
    width: int = 1
    variability: str = "continuous"

    @property
    def kind(self) -> str:
        """``"real"``, ``"integer"`` or ``"boolean"`` (see :data:`KIND_OF_TYPE`)."""
        return KIND_OF_TYPE[self.type]


def unit_of(variable: Any) -> str:
    """The variable's unit, else its declared type's unit, else ``"1"``."""
    unit = getattr(variable, "unit", None)
    if not unit and getattr(variable, "declaredType", None) is not None:
        unit = getattr(variable.declaredType, "unit", None)
    return unit or "1"


def array_width(variable: Any, by_vr: dict[int, Any], values: dict[str, Any]) -> int:
    """Number of scalar elements of an FMI 3.0 variable (1 for a scalar).

    Parameters
    ----------
    variable : fmpy ModelVariable
    by_vr : dict
        Variables by value reference (to resolve dimensions held by structural parameters).
    values : dict
        Values the user gives to (structural) parameters, by name; they override the start.
    """
    width = 1
    for dim in getattr(variable, "dimensions", None) or []:
        if dim.start is not None:
            size = int(dim.start)
        else:
            holder = dim.variable if dim.variable is not None else by_vr[dim.valueReference]
            size = int(values.get(holder.name, holder.start))
        width *= size
    return width


def _port(name: str, vs: list[Any], width: int) -> FMUPort:
    first = vs[0]
    return FMUPort(
        name=name,
        variables=tuple(v.name for v in vs),
        value_references=tuple(v.valueReference for v in vs),
        unit=unit_of(first),
        description=first.description or "",
        type=first.type,
        width=width,
        variability=first.variability or "continuous",
    )


def group_ports(variables: list[Any], widths: dict[str, int] | None = None) -> list[FMUPort]:
    """Group structured names ``x[1]..x[n]`` into vector ports; keep the rest scalar.

    ``widths`` gives the element count of FMI 3.0 array variables (by name); such a
    variable is a port of its own. A structured group is one port only if its indices are
    1..n and all its elements have one type; otherwise each element is a port named as in
    the FMU.
    """
    widths = widths or {}
    groups: dict[str, dict[int, Any]] = collections.OrderedDict()
    order: list[tuple[str, Any]] = []  # (port name, the scalar variable or None for a group)
    for v in variables:
        base, index = split_element(v.name)
        if index is not None and widths.get(v.name, 1) == 1:
            if base not in groups:
                groups[base] = {}
                order.append((base, None))
            groups[base][index] = v
        else:
            order.append((v.name, v))
    ports: list[FMUPort] = []
    for name, scalar in order:
        if scalar is not None:
            ports.append(_port(name, [scalar], widths.get(name, 1)))
            continue
        elements = groups[name]
        vs = [elements[i] for i in sorted(elements)]
        if sorted(elements) == list(range(1, len(elements) + 1)) and len({v.type for v in vs}) == 1:
            ports.append(_port(name, vs, len(vs)))
        else:  # not a clean 1..n vector of one type: one scalar port per element
            ports += [_port(v.name, [v], 1) for v in vs]
    return ports


def unmapped_variables(model_description: Any) -> list[tuple[str, str, str]]:
    """``(name, type, causality)`` of every variable that has no port but matters to a user.

    Inputs and outputs of type String or Binary, and every FMI 3.0 Clock (any causality).
    """
    out = []
    for v in model_description.modelVariables:
        if v.type == "Clock" or (v.type in UNMAPPED_TYPES and v.causality in ("input", "output")):
            out.append((v.name, v.type, v.causality))
    return out


def has_feedthrough(model_description: Any, outputs: set[str]) -> bool:
    """Whether an output (by variable name) depends directly on an input (ModelStructure).

    An ``<Output>`` / ``<Unknown>`` without a ``dependencies`` attribute depends on every
    known (FMI 2.0 and 3.0), hence on the inputs.
    """
    has_inputs = any(v.causality == "input" for v in model_description.modelVariables)
    if not has_inputs:
        return False
    for unknown in model_description.outputs:
        if unknown.variable is None or unknown.variable.name not in outputs:
            continue
        if unknown.dependencies is None:
            return True
        if any(dep.causality == "input" for dep in unknown.dependencies):
            return True
    return False


def feedthrough_outputs(model_description: Any, ports: Iterable[FMUPort]) -> frozenset[str]:
    """The port names among ``ports`` one of whose variables depends directly on an input.

    Read from ``<ModelStructure>`` as :func:`has_feedthrough` reads it, port by port.
    """
    return frozenset(p.name for p in ports if has_feedthrough(model_description, set(p.variables)))
