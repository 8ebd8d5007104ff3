"""The numpy oracles: a second, independent implementation of every controller's sample step.

The package holds one implementation of each control law, the CasADi function that the
compiled block, its accelerated form and its FMU all run (``nnpid_cosim.controllers.laws``).
The tests check it against the readable numpy code here, written from the equations of
``docs/algorithms.md`` with no CasADi in it: the same state dictionary, the same sample step.

:func:`reference_class` gives, for a package controller class, the class that steps with
the oracle: a subclass (so its settings, checks, inspection properties and initial state are
the package's) whose life cycle (``outputs``, ``step``, ``step_control``, ``state``,
``diagnostics``, ``as_iosys``) runs the numpy step on a state dictionary
(:class:`~reference.stepping.ReferenceStepping`). :func:`make_reference` is
``make_controller`` for it.

The MIMO baselines (``computed-torque``, ``lqr-i``) have no oracle here: their tests compare
the law with hand computations (``tests/test_baselines.py``, ``tests/test_gear_efficiency.py``).
"""

from __future__ import annotations

from typing import Any

from nnpid_cosim.controllers.ckf_nnpid import HybridCKFNNPID
from nnpid_cosim.controllers.nnpid import GradientNNPID
from nnpid_cosim.controllers.nnpid_ac import NNPIDAC
from nnpid_cosim.controllers.pid import PID
from nnpid_cosim.controllers.registry import controller_class, stored_settings

from . import learners, nnpid_ac, pid
from .stepping import ReferenceStepping

__all__ = ["ReferenceStepping", "make_reference", "reference_class"]

#: the package class -> (its numpy sample step, its diagnostics), most derived first
ORACLES: tuple[tuple[type, Any, Any], ...] = (
    (NNPIDAC, nnpid_ac.step, nnpid_ac.diagnostic_arrays),
    (HybridCKFNNPID, learners.ckf_nnpid_step, learners.filtered_diagnostic_arrays),
    (GradientNNPID, learners.gradient_nnpid_step, learners.diagnostic_arrays),
    (PID, pid.step, pid.diagnostic_arrays),
)

_CLASSES: dict[type, type] = {}


def reference_class(cls: type) -> type:
    """The subclass of the package's controller class ``cls`` that steps with its oracle."""
    if cls not in _CLASSES:
        found = [(step, diag) for base, step, diag in ORACLES if issubclass(cls, base)]
        if not found:
            raise TypeError(f"no numpy oracle for {cls.__name__}")
        step, diagnostics = found[0]
        name = f"Reference{cls.__name__}"
        made = type(
            name,
            (ReferenceStepping, cls),
            {"_compute": step, "_diagnostic_arrays": diagnostics, "__module__": __name__,
             "__qualname__": name},
        )  # fmt: skip
        globals()[name] = made  # found by name: instances pickle
        _CLASSES[cls] = made
    return _CLASSES[cls]


def make_reference(name: str, seed: int | str | None = None, *, registered: bool = True,
                   **overrides: Any) -> Any:  # fmt: skip
    """``make_controller(name, seed, registered=..., **overrides)`` stepped by the oracle."""
    kwargs = stored_settings(name) if registered else {}
    kwargs.update(overrides)
    return reference_class(controller_class(name))(seed=seed, **kwargs)
