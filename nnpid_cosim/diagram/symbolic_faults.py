"""Symbolic (CasADi) forms of the fault blocks: a stuck actuator and a sensor dropout.

Part of :mod:`.symbolic` (its library of built-in forms, see there for the contract), kept
apart to keep that module small.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..blocks.symbolic_step import SymbolicStep
from .symbolic_util import _select, _time_threshold

__all__: list[str] = []


def _window(block) -> np.ndarray:
    """``[start, end]`` thresholds of a fault window (``active(t)`` of the block)."""
    return np.array([_time_threshold(block.start), _time_threshold(block.end)])


def _active(t, p):
    return ca.logic_and(t >= p[0], ca.logic_not(t >= p[1]))


def _stuck_actuator(block, h: float) -> SymbolicStep:
    mask = tuple(bool(m) for m in block.mask)

    def outputs(t, x, p, ins, tab):
        active, u = _active(t, p), ins["u"]
        y = [_select(active, p[2 + i], u[i]) if m else u[i] for i, m in enumerate(mask)]
        return {"y": ca.vertcat(*y)}

    return SymbolicStep(("StuckActuator", mask), np.zeros(0),
                        np.concatenate([_window(block), block.value]), outputs)  # fmt: skip


def _sensor_dropout(block, h: float) -> SymbolicStep:
    """State ``[holding (0 or 1), held value]``: the block's ``_held`` (None or an array)."""
    mask = tuple(bool(m) for m in block.mask)
    w = len(mask)
    held = block._held
    x0 = np.zeros(1 + w) if held is None else np.concatenate([[1.0], held])

    def outputs(t, x, p, ins, tab):
        hold, u = ca.logic_and(x[0] == 1, _active(t, p)), ins["u"]
        y = [_select(hold, x[1 + i], u[i]) if m else u[i] for i, m in enumerate(mask)]
        return {"y": ca.vertcat(*y)}

    def update(t, x, p, ins, tab):
        start = ca.vertcat(1.0, ins["u"])
        new = _select(x[0] == 1, x, start)
        return _select(_active(t, p), new, ca.MX.zeros(1 + w)), None

    def set_state(x):
        block._held = None if x[0] == 0 else np.array(x[1:], dtype=float)

    return SymbolicStep(("SensorDropout", mask), x0, _window(block), outputs, update,
                        set_state=set_state)  # fmt: skip
