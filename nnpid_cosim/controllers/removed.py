"""The refusal of a name that the package no longer holds: the numpy steps of the laws.

The package holds one implementation of each control law, its CasADi function
(:mod:`nnpid_cosim.controllers.laws`); the numpy implementation it held until 2026-12-22 is
the tests' oracle now (``tests/reference/`` in the repository). A module-level name of that
code raises :class:`RemovedNameError` (an ``ImportError``, so that ``from ... import`` shows
the message), a removed method an ``AttributeError``, each saying where the code went.
"""

from __future__ import annotations

from nnpid_cosim.errors import NnpidCosimError

__all__ = ["REMOVED", "RemovedNameError", "removed"]


class RemovedNameError(NnpidCosimError, ImportError):
    """A name of the numpy law steps that the package no longer holds."""


#: (owner, name) -> where the same computation is now
REMOVED: dict[tuple[str, str], str] = {
    ("nnpid_cosim.controllers.regressors", "pid_regressors"): "reference/regressors.py",
    ("nnpid_cosim.controllers.sensitivity", "update_sensitivity"): "reference/sensitivity.py",
    ("nnpid_cosim.controllers.td_critic", "quadratic_features"): "reference/critics.py",
    ("nnpid_cosim.controllers.td_critic", "td_update"): "reference/critics.py",
    ("nnpid_cosim.controllers.td_critic", "greedy_command"): "reference/critics.py",
    ("nnpid_cosim.controllers.hdp_critic", "value_features"): "reference/critics.py",
    ("PIDActor", "phi"): "reference/actor.py",
    ("PIDActor", "dphi"): "reference/actor.py",
    ("PIDActor", "command"): "reference/actor.py",
    ("PIDActor", "evaluate"): "reference/actor.py",
    ("PIDActor", "gradient"): "reference/actor.py",
}


def removed(owner: str, name: str) -> Exception:
    """The error for ``owner.name`` (a module's or a class's name): what it was and where
    its computation is now (:class:`RemovedNameError` for a module's name, ``AttributeError``
    for a class's); a plain ``AttributeError`` for any other name."""
    where = REMOVED.get((owner, name))
    if where is None:
        return AttributeError(f"{owner!r} has no attribute {name!r}")
    error = RemovedNameError if owner.startswith("nnpid_cosim.") else AttributeError
    return error(
        f"{owner}.{name} was removed: it was the numpy form of a control law's step, and the "
        "package now holds one implementation of each law, its CasADi function "
        "(nnpid_cosim.controllers.laws; the blocks run it compiled, or with "
        f"backend='casadi'); the numpy form is the tests' oracle, tests/{where}"
    )
