"""The variable table of a diagram FMU: its boundary ports and its blocks' parameters.

:func:`diagram_table` makes the :class:`~nnpid_cosim.fmus.table.ModelTable` of a whole
diagram exported as one FMU (:mod:`~nnpid_cosim.fmus.diagram_fmu`): the declared inputs, the
declared outputs (named as in the CSV: ``arm.q[2]``, a scalar ``arm.payload``), and one
parameter per entry of the fused step's runtime parameter vector ``p`` that is a setting of
a block (:func:`block_parameters`), named ``block.setting`` or ``block.setting[i]`` (1-based),
start value the file's.

Entries of ``p`` that are not settings as such (a Step's time threshold, the arm's substep
length, a LinearPlant's discretised matrices, a fault window's thresholds, a Pulse train's
unused period) are fixed at build: the model file takes them from a table
(``M_P_VALUE``). The entries of a block kind this module does not know are exposed as
``block.p[i]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .table import UNITS, FmuVariable, real

__all__ = ["BlockParameter", "block_parameters", "parameter_rows"]


@dataclass(frozen=True)
class BlockParameter:
    """One FMU parameter: an entry of a block's runtime parameter vector.

    Attributes
    ----------
    setting : str
        The block's setting, ``payload`` or ``amplitude[2]`` (1-based).
    unit : str or None
        Its unit (None: dimensionless or not known).
    description : str
        What it is.
    lower, upper : float or None
        The accepted range (None: unbounded).
    lower_open, upper_open : bool
        Whether the bound itself is refused.
    """

    setting: str
    unit: str | None
    description: str
    lower: float | None = None
    upper: float | None = None
    lower_open: bool = False
    upper_open: bool = False


def _vector(base: str, n: int, unit: str | None, text: str) -> list[BlockParameter | None]:
    if n == 1:
        return [BlockParameter(base, unit, text)]
    return [BlockParameter(f"{base}[{i + 1}]", unit, f"{text}, element {i + 1}") for i in range(n)]


def _unit(block: Any, port: str, kind: str = "output_ports") -> str | None:
    ports = getattr(block, kind, {})
    return ports[port].unit if port in ports else None


def _arm(block: Any) -> list[BlockParameter | None]:
    from nnpid_cosim.plants.parameters import PARAMETER_NAMES, PARAMETER_TABLE

    specs = {s.name: s for s in PARAMETER_TABLE}
    out: list[BlockParameter | None] = []
    for name in PARAMETER_NAMES:
        s = specs[name]
        out.append(BlockParameter(
            name, s.unit, f"{s.description} (accepted {s.range_text()} {s.unit})",
            float(s.lower), None if math.isinf(s.upper) else float(s.upper), s.lower_open,
        ))  # fmt: skip
    return [*out, None]  # the substep length h / substeps: fixed by the diagram's step


def _controller(block: Any) -> list[BlockParameter | None]:
    from nnpid_cosim.controllers.laws import law_of

    from .controller import fmu_unit

    out: list[BlockParameter | None] = []
    for q in law_of(block).parameters:
        if q.name == "ts":  # the sample period: the diagram's schedule, fixed at build
            out.append(None)
            continue
        unit = fmu_unit(q.unit)
        out.append(BlockParameter(
            q.name, unit, f"{q.description} (accepted {q.range_text()} {q.unit})",
            None if math.isinf(q.lower) else float(q.lower),
            None if math.isinf(q.upper) else float(q.upper),
            bool(q.lower_open), bool(q.upper_open),
        ))  # fmt: skip
    return out


def _gain(block: Any) -> list[BlockParameter | None]:
    K = np.asarray(block.k, dtype=float)
    if K.ndim == 2:
        rows, cols = K.shape
        return [
            BlockParameter(f"k[{i + 1},{j + 1}]", None, f"gain matrix entry ({i + 1}, {j + 1})")
            for j in range(cols)
            for i in range(rows)
        ]  # fmt: skip  (column-major, as the form's p)
    return _vector("k", K.size, None, "gain")


def _known(kind: str, block: Any, size: int) -> list[BlockParameter | None] | None:
    """The parameters of a block of a known kind, or None for an unknown kind."""
    y = _unit(block, "y")
    if kind == "Constant":
        return _vector("value", size, y, "constant value")
    if kind == "Step":
        w = (size - 1) // 2
        return [None, *_vector("initial", w, y, "value before the step"),
                *_vector("final", w, y, "value from the step time on")]  # fmt: skip
    if kind == "Pulse":
        w = (size - 3) // 2
        periodic = block.period is not None
        return [BlockParameter("start", "s", "time of the first pulse"),
                BlockParameter("duration", "s", "length of each pulse"),
                BlockParameter("period", "s", "period of the pulse train") if periodic else None,
                *_vector("amplitude", w, y, "value during a pulse"),
                *_vector("baseline", w, y, "value outside the pulses")]  # fmt: skip
    if kind == "Gain":
        return _gain(block)
    if kind == "Saturation":
        w = size // 2
        return [*_vector("lower", w, y, "lower limit"), *_vector("upper", w, y, "upper limit")]
    if kind == "StuckActuator":
        return [None, None, *_vector("value", size - 2, y, "value of the stuck channels")]
    if kind in ("LinearPlant", "SensorDropout", "Sum", "UnitDelay", "MeasurementNoise"):
        return [None] * size  # discretised matrices, window thresholds: fixed at build
    if kind == "ArmPlantBlock":
        return _arm(block)
    if kind == "JointController":
        return _controller(block)
    return None


def block_parameters(kind: str, block: Any, size: int) -> list[BlockParameter | None]:
    """One :class:`BlockParameter` (or None: fixed at build) per entry of a block's runtime
    parameter vector of length ``size``; ``kind`` is the first item of its symbolic form's
    key (``"ArmPlantBlock"``). An unknown kind, or a layout of another length than
    expected, gives ``p[1]`` .. ``p[size]``."""
    known = _known(kind, block, size)
    if known is not None and len(known) == size:
        return known
    return _vector("p", size, None, "entry of the runtime parameter vector of its form")


def parameter_rows(
    name: str, block: Any, kind: str, p: np.ndarray, taken: set[str]
) -> list[FmuVariable | None]:
    """One parameter variable (without slot) per entry of a block's runtime parameters
    ``p``, or None for an entry fixed at build (:func:`block_parameters`).

    ``name`` is the block's name in the diagram, ``kind`` its form's kind; a parameter named
    like an input or output in ``taken`` gets ``_setting`` (``ctl.u_setting``). The start
    value is the entry's value (the file's setting).
    """
    rows: list[FmuVariable | None] = []
    for entry, value in zip(block_parameters(kind, block, p.size), p.tolist(), strict=True):
        if entry is None:
            rows.append(None)
            continue
        full = f"{name}.{entry.setting}"
        if full in taken or full.split("[")[0] in taken:
            base, _, index = entry.setting.partition("[")
            full = f"{name}.{base}_setting" + (f"[{index}" if index else "")
        unit: str | None = entry.unit if entry.unit in UNITS else None
        text = entry.description or ""
        if entry.unit not in (None, "1") and unit is None:
            text += f" (unit {entry.unit})"
        rows.append(real(
            full, "parameter", unit, "p", "PARAMETER", f"{name}: {text}",
            start=float(value), lower=entry.lower, upper=entry.upper,
            lower_open=entry.lower_open, upper_open=entry.upper_open,
        ))  # fmt: skip
    return rows
