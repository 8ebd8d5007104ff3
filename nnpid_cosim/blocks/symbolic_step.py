"""``SymbolicStep``: a block over one of its periods as CasADi expressions.

What a block's own ``symbolic_step(h)`` returns, and what the built-in forms of
:mod:`nnpid_cosim.diagram.symbolic` build, for the accelerated run mode
(:mod:`nnpid_cosim.diagram.accelerate`). It lives with the block contract so that a block
can carry its accelerated form without importing the master; see
:mod:`nnpid_cosim.diagram.symbolic` for the symbols and the semantics.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Outputs", "StepFailure", "SymbolicStep"]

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
        the state's named parts, e.g. a controller's weights ``"w"``), ``"replay_inputs"``
        (``replay(times, inputs)`` called after the loop with the block's tick times and its
        input values there, up to the last completed sample: how a Recorder keeps them).
    libraries : tuple of pathlib.Path
        Shared libraries the expressions call (``casadi.external`` functions of the
        blocks' own compiled code, see :mod:`nnpid_cosim.diagram.compiled_calls`): the
        fused loop is linked against them.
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
