"""Helpers shared by the blocks' symbolic forms (their ``symbolic_step``, see
:mod:`nnpid_cosim.blocks.symbolic_step`): time thresholds and short-circuit selection."""

from __future__ import annotations

import casadi as ca

__all__: list[str] = []


def _time_threshold(t_event: float) -> float:
    """The smallest sample time that counts as having reached ``t_event`` (see
    :func:`nnpid_cosim.blocks._util.time_reached`, which the expression reproduces)."""
    from ._util import TIME_TOLERANCE

    return t_event - TIME_TOLERANCE * max(1.0, abs(t_event))


def _reached(t: ca.MX, t_event: ca.MX) -> ca.MX:
    """``time_reached(t, t_event)`` on symbols (the same floating-point operations)."""
    from ._util import TIME_TOLERANCE

    return t >= t_event - TIME_TOLERANCE * ca.fmax(1.0, ca.fabs(t_event))


def _select(cond: ca.MX, a: ca.MX, b: ca.MX) -> ca.MX:
    """``a if cond else b`` (short-circuit: the untaken branch's value never mixes in)."""
    return ca.if_else(cond, a, b, True)
