"""Parameters of an FMU: which names may be set, their values checked against the XML.

:func:`resolve_parameters` turns the user's ``{name: value}`` into ``[(variable, value)]``
before anything is loaded, refusing unknown names (listing the settable parameters),
variables that cannot be set (naming causality and variability), values of the wrong type
and numbers outside the model description's ``min``/``max`` (naming the accepted range).
An Enumeration takes an item's name or its value. A vector may be given whole:
``{"p": [..]}`` for the FMI 2.0 elements ``p[1]..p[n]`` or for an FMI 3.0 array ``p``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from nnpid_cosim.errors import accepted_text, range_message

from ...element_names import split_element
from .description import KIND_OF_TYPE, unit_of
from .errors import FMUError

__all__ = ["check_range", "resolve_parameters", "settable_variables"]

_SETTABLE_CAUSALITIES = ("parameter", "structuralParameter", "input")


def settable_variables(model_description: Any) -> dict[str, Any]:
    """Variables a user may give a start value: parameters and inputs that are not constant."""
    return {
        v.name: v
        for v in model_description.modelVariables
        if v.causality in _SETTABLE_CAUSALITIES and v.variability != "constant"
    }


def _enumeration_value(fmu: str, variable: Any, value: Any) -> Any:
    """An Enumeration parameter given by an item's name becomes the item's value."""
    if variable.type != "Enumeration" or not isinstance(value, str):
        return value
    items = getattr(variable.declaredType, "items", None) or []
    for item in items:
        if item.name == value:
            return int(item.value)
    accepted = accepted_text((f"{i.name!r} ({i.value})" for i in items), empty="integers")
    raise FMUError(
        f"FMUBlock {fmu}: parameter {variable.name!r} = {value!r} is not an item of its "
        f"enumeration; {accepted}"
    )


def _check_type(fmu: str, variable: Any, value: Any) -> None:
    kind = KIND_OF_TYPE.get(variable.type)
    values = list(np.ravel(value)) if np.ndim(value) else [value]
    for x in values:
        if kind == "real":
            ok = isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)
        elif kind == "integer":
            ok = (isinstance(x, (int, np.integer)) and not isinstance(x, bool)) or (
                isinstance(x, (float, np.floating)) and float(x).is_integer()
            )
        elif kind == "boolean":
            ok = isinstance(x, (bool, np.bool_)) or x in (0, 1)
        else:  # String
            ok = isinstance(x, str)
        if not ok:
            raise FMUError(
                f"FMUBlock {fmu}: parameter {variable.name!r} is {variable.type}, got {value!r}"
            )


def check_range(fmu: str, variable: Any, value: Any) -> None:
    """Refuse a number outside the variable's ``min``/``max`` (model description)."""
    if KIND_OF_TYPE.get(variable.type) not in ("real", "integer"):
        return
    lo = None if variable.min is None else float(variable.min)
    hi = None if variable.max is None else float(variable.max)
    for x in list(np.ravel(value)) if np.ndim(value) else [value]:
        number = float(x)
        if (
            math.isnan(number)
            or (lo is not None and number < lo)
            or (hi is not None and number > hi)
        ):
            unit = unit_of(variable)
            accepted = (
                f"[{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"
            )
            raise FMUError(
                range_message(
                    f"FMUBlock {fmu}: parameter {variable.name!r}",
                    value,
                    accepted,
                    unit,
                    detail=" (the model description's min/max)",
                )  # fmt: skip
            )


def resolve_parameters(
    fmu: str, model_description: Any, given: dict[str, Any], widths: dict[str, int]
) -> list[tuple[Any, Any]]:
    """Return ``[(variable, value)]`` for the given start values, or raise listing names.

    ``widths`` gives the element count of FMI 3.0 array variables by name.
    """
    by_name = {v.name: v for v in model_description.modelVariables}
    settable = settable_variables(model_description)
    vectors: dict[str, list[tuple[int, Any]]] = {}
    for name, v in settable.items():
        base, index = split_element(name)
        if index is not None:
            vectors.setdefault(base, []).append((index, v))
    resolved: list[tuple[Any, Any]] = []
    problems: list[str] = []
    for name, value in given.items():
        if name in settable:
            width = widths.get(name, 1)
            if width > 1 and np.size(value) != width:
                problems.append(f"{name!r} is an array of {width} elements, got {value!r}")
                continue
            resolved.append((settable[name], value))
        elif name in vectors and np.ndim(value) == 1:
            elements = sorted(vectors[name], key=lambda e: e[0])
            if len(value) != len(elements):
                problems.append(
                    f"{name!r} has {len(elements)} elements in the FMU, got {len(value)} values"
                )
                continue
            resolved += [(v, x) for (_, v), x in zip(elements, value, strict=True)]
        elif name in by_name:
            v = by_name[name]
            problems.append(
                f"{name!r} cannot be set (causality {v.causality}, variability {v.variability})"
            )
        else:
            problems.append(f"unknown variable {name!r}")
    if problems:
        names = sorted(
            {
                (split_element(n)[0] + "[..]") if split_element(n)[1] is not None else n
                for n, v in settable.items()
                if v.causality != "input"
            }
        )
        raise FMUError(
            f"FMUBlock {fmu}: "
            + "; ".join(problems)
            + f". Settable parameters: {', '.join(names) or 'none'}"
        )
    resolved = [(v, _enumeration_value(fmu, v, value)) for v, value in resolved]
    for v, value in resolved:
        _check_type(fmu, v, value)
        check_range(fmu, v, value)
    return resolved
