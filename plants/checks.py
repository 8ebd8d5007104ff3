"""The arm's step errors, written once: the Newton residual, a non-finite input, the payload.

The plant (:class:`~nnpid_cosim.plants.ArmPlant`), its block
(:class:`~nnpid_cosim.blocks.arm.ArmPlantBlock`) and the block's accelerated form (which
finds the failing step after the compiled loop, from its recorded residuals and inputs)
raise these errors with these messages; each builds its message here, so the three cannot
drift apart.
"""

from __future__ import annotations

import numpy as np

from .parameters import PARAMETER_TABLE

__all__ = ["newton_message", "non_finite_message", "payload_message"]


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


def payload_message(value: float, t: float) -> str | None:
    """The message of a payload input out of its accepted range, or None when accepted.

    Parameters
    ----------
    value : float
        The payload (kg) read from the block's ``payload`` input.
    t : float
        The sample time (s) it was read at.
    """
    spec = next(s for s in PARAMETER_TABLE if s.name == "payload")
    if spec.accepts(value):
        return None
    return (
        f"ArmPlantBlock input payload = {value!r} kg at t = {t:.9g} s is out of range; "
        f"accepted: {spec.range_text()} kg"
    )
