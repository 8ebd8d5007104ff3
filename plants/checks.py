"""The arm's step errors, written once: the Newton residual, a non-finite input, the payload.

The payload has one rule, :func:`payload_problem`: a real number (not a bool or a string),
finite, in the payload's range of ``PARAMETER_TABLE`` ([0, 50] kg). A scenario, a
``PayloadChange`` block and the arm's ``payload`` input all check it with this function;
``ArmParameters`` checks every field (the payload included) against the same table entry.

The plant (:class:`~nnpid_cosim.plants.ArmPlant`), its block
(:class:`~nnpid_cosim.blocks.arm.ArmPlantBlock`) and the block's accelerated form (which
finds the failing step after the compiled loop, from its recorded residuals and inputs)
raise these errors with these messages; each builds its message here, so the three cannot
drift apart.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nnpid_cosim.errors import range_message

from .parameters import PARAMETER_TABLE

__all__ = [
    "check_payload", "newton_message", "non_finite_message", "payload_message", "payload_problem",
]  # fmt: skip

_PAYLOAD = next(s for s in PARAMETER_TABLE if s.name == "payload")


def newton_message(worst: float, tolerance: float, h: float) -> str:
    """The message of a Radau step whose Newton iterations did not converge.

    Parameters
    ----------
    worst : float
        Largest Newton residual of the step's substeps (rad/s).
    tolerance : float
        Largest accepted residual (rad/s), :attr:`ArmPlant.newton_tolerance`.
    h : float
        The communication step (s).
    """
    return (
        f"the Radau step did not converge (Newton residual {worst:.3g} rad/s > "
        f"{tolerance:g}); use more substeps or a shorter step than h = {h:g} s"
    )


def non_finite_message(name: str, value: np.ndarray) -> str:
    """The message of a plant input ``name`` (``"x"``, ``"u"`` or ``"tau_d"``) holding NaN
    or Inf; ``value`` is the input's array (rad, rad/s, A; V; N m)."""
    return f"plant input {name} is not finite: {value}"


def payload_problem(what: str, value: Any, *, at: str = "") -> str | None:
    """Why ``value`` is not an accepted payload, or None when it is: the one payload rule.

    Parameters
    ----------
    what : str
        What the value is, as the message names it (``"PayloadChange payload"``).
    value : object
        The payload given (kg): a real number (a bool or a string is not), finite, in the
        payload's range of ``PARAMETER_TABLE`` ([0, 50] kg).
    at : str
        When it was read, after the value (``" at t = 0.01 s"``; empty by default).
    """
    number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )
    if number and _PAYLOAD.accepts(float(value)):
        return None
    return range_message(what, value, _PAYLOAD.range_text(), "kg", at=at)


def check_payload(what: str, value: Any) -> float:
    """Return the payload ``value`` (kg) as a float, or raise ``ValueError`` with
    :func:`payload_problem`'s message (``PayloadChange payload = 60.0 kg is out of range;
    accepted: [0, 50] kg``)."""
    problem = payload_problem(what, value)
    if problem is not None:
        raise ValueError(problem)
    return float(value)


def payload_message(value: float, t: float) -> str | None:
    """The message of a payload input out of its accepted range, or None when accepted.

    Parameters
    ----------
    value : float
        The payload (kg) read from the block's ``payload`` input.
    t : float
        The sample time (s) it was read at.
    """
    return payload_problem("ArmPlantBlock input payload", value, at=f" at t = {t:.9g} s")
