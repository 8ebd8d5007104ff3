"""The :class:`SymbolicStep` of a block and the helpers its expressions share.

The contract is described in :mod:`.symbolic` (which re-exports :class:`SymbolicStep` and
:data:`StepFailure`); the forms of the library blocks are there and in
:mod:`.symbolic_faults`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["StepFailure", "SymbolicStep"]

#: (index into the block's ticks, the exception the block would have raised in step())
StepFailure = tuple[int, Exception]

Outputs = Callable[..., Mapping[str, Any]]


@dataclass
class SymbolicStep:
    """One block as CasADi expressions over one of its periods (see the module docstring).

    Attributes
    ----------
    key : tuple
        The structure of the expressions (hashable; equal keys give equal expressions).
    x0 : numpy.ndarray
        The state after ``initialize(t0)`` (empty for a stateless block).
    p : numpy.ndarray
        The numeric parameters (a runtime input of the compiled loop).
    outputs : callable
        ``outputs(t, x, p, inputs, table) -> {port: MX}``; ``inputs`` maps the input ports to
        MX column vectors, or is None when the block has no direct feedthrough.
    update : callable or None
        ``update(t, x, p, inputs, table) -> (x_next, monitor)`` (MX, MX column vector or
        None); None for a block without ``step``.
    log : callable or None
        ``log(t, x, p, inputs, table) -> {signal: MX}`` of the block's logged signals.
    table_width : int
        Width of the exogenous table (0: none).
    table : callable or None
        ``table(times) -> array (len(times), table_width)`` for the block's tick times (s):
        called once per run, before the loop.
    check : callable or None
        ``check(monitor, inputs, ticks) -> (j, exception) | None``: ``monitor`` the monitor
        values of the block's steps (one row per tick j that was stepped, at sample
        ``ticks[j]``), ``inputs`` the input values at those samples; the first failing
        step and the exception ``step()`` would have raised there.
    set_state : callable or None
        ``set_state(x)`` writes the final state back into the block after a complete run
        (and the state after each step while the watches of the block are replayed).
    extra : dict
        Optional hints for the master: ``"state_from_outputs"`` (the outputs are the state,
        handed to ``check`` as ``inputs["x"]``), ``"fast_set_state"`` (a cheaper
        ``set_state`` for the watch replay), ``"state_arrays"`` (``{name: (lo, hi)}`` of
        the state's named parts, e.g. a controller's weights ``"w"``).
    libraries : tuple of pathlib.Path
        Shared libraries the expressions call (``casadi.external`` functions of the
        blocks' own compiled code, see :mod:`.compiled_calls`): the fused loop is linked
        against them.
    """

    key: tuple
    x0: np.ndarray
    p: np.ndarray
    outputs: Outputs
    update: Callable[..., tuple[Any, Any]] | None = None
    log: Outputs | None = None
    table_width: int = 0
    table: Callable[[np.ndarray], np.ndarray] | None = None
    check: Callable[..., StepFailure | None] | None = None
    set_state: Callable[[np.ndarray], None] | None = None
    extra: dict = field(default_factory=dict)
    libraries: tuple = ()


def _time_threshold(t_event: float) -> float:
    """The smallest sample time that counts as having reached ``t_event`` (see
    :func:`nnpid_cosim.blocks._util.time_reached`, which the expression reproduces)."""
    from ..blocks._util import TIME_TOLERANCE

    return t_event - TIME_TOLERANCE * max(1.0, abs(t_event))


def _reached(t: ca.MX, t_event: ca.MX) -> ca.MX:
    """``time_reached(t, t_event)`` on symbols (the same floating-point operations)."""
    from ..blocks._util import TIME_TOLERANCE

    return t >= t_event - TIME_TOLERANCE * ca.fmax(1.0, ca.fabs(t_event))


def _select(cond: ca.MX, a: ca.MX, b: ca.MX) -> ca.MX:
    """``a if cond else b`` (short-circuit: the untaken branch's value never mixes in)."""
    return ca.if_else(cond, a, b, True)
