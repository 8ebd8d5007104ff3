"""The start values of an FMU's input ports (``FMUBlock(..., unconnected="start")``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .description import FMUPort
from .errors import FMUError

__all__ = ["start_values"]


def _numbers(text: Any, variable: str, fmu: str) -> list[float]:
    """A start attribute as numbers: ``"1.5"``, ``"0 0 0"`` (an FMI 3.0 array), ``"true"``."""
    if text is None:
        raise FMUError(
            f"FMUBlock {fmu}: the input {variable!r} has no start value, so it cannot be held "
            "at one (unconnected='start'); wire it, or give it in parameters={...}"
        )
    items = str(text).split() if isinstance(text, str) else list(np.ravel(text))
    out = []
    for item in items:
        word = str(item).strip().lower()
        out.append(1.0 if word == "true" else 0.0 if word == "false" else float(item))
    return out


def start_values(
    fmu: str, ports: Sequence[FMUPort], md: Any, given: Mapping[str, Any]
) -> dict[str, np.ndarray]:
    """``{port: values}`` of every input port at its variables' start values, a value given
    in ``parameters`` (by variable or by port name) replacing the FMU's."""
    by_name = {v.name: v for v in md.modelVariables}
    out: dict[str, np.ndarray] = {}
    for port in ports:
        if port.name in given:
            values = np.ravel(np.asarray(given[port.name], dtype=float))
        else:
            numbers: list[float] = []
            for var in port.variables:
                numbers += _numbers(given.get(var, by_name[var].start), var, fmu)
            values = np.asarray(numbers, dtype=float)
        if values.size == 1 and port.width > 1:
            values = np.full(port.width, float(values[0]))
        if values.size != port.width:
            raise FMUError(f"FMUBlock {fmu}: the start value of input {port.name!r} has "
                           f"{values.size} elements, the port {port.width}")  # fmt: skip
        out[port.name] = values
    return out
