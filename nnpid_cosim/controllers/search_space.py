"""What the tuner searches for one registered name: :class:`Parameter`, :class:`Choice`,
:class:`SearchSpace`.

The spaces themselves are declared with their controllers in
:mod:`~nnpid_cosim.controllers.registry`; :mod:`nnpid_cosim.experiments.tuning.spaces` is the
tuner's view of them. A real setting's hard limits (what widening never passes) are the
bounds its control law declares (the ``_Param`` bounds of :mod:`~nnpid_cosim.controllers.laws`)
unless the space states narrower ones
(:func:`~nnpid_cosim.controllers.registry.hard_limits`); a setting that is no entry of
the law (an initial variance, a design rule's frequency) is limited to ``(0, inf)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Choice", "Parameter", "SearchSpace"]


@dataclass(frozen=True)
class Parameter:
    """One searched real setting.

    Parameters
    ----------
    name : str
        Keyword argument of the controller class.
    low, high : float
        Initial bounds (``unit``), 0 < low < high for a log scale.
    unit : str
        Unit of the setting.
    meaning : str
        One line.
    log : bool
        Sample on a log scale.
    hard_low, hard_high : float or None
        Limits that widening never passes; None (the default): the bound the controller's
        law declares for the setting
        (:func:`~nnpid_cosim.controllers.registry.hard_limits`). State one only where the search
        is deliberately narrower than the law.
    """

    name: str
    low: float
    high: float
    unit: str
    meaning: str
    log: bool = True
    hard_low: float | None = None
    hard_high: float | None = None

    def __post_init__(self) -> None:
        lo = -math.inf if self.hard_low is None else self.hard_low
        hi = math.inf if self.hard_high is None else self.hard_high
        if not (lo <= self.low < self.high <= hi):
            raise ValueError(f"{self.name}: need hard_low <= low < high <= hard_high")
        if self.log and self.low <= 0:
            raise ValueError(f"{self.name}: a log-scale range needs low > 0, got {self.low}")


@dataclass(frozen=True)
class Choice:
    """One searched categorical setting (``choices`` are keyword values of the class)."""

    name: str
    choices: tuple[Any, ...]
    meaning: str
    unit: str = "-"


@dataclass(frozen=True)
class SearchSpace:
    """What is searched for one registered name.

    Parameters
    ----------
    controller : str
        The tuned name (``pid-search``, a learner, or a variant such as ``nnpid-ac-td``).
    base : str
        Registry name whose class is built, from the class defaults (``pid`` for
        ``pid-search``).
    parameters : tuple of Parameter or Choice
        The searched settings.
    fixed : mapping
        Settings passed unchanged to every trial.
    seeded : bool
        Whether the controller depends on the seed (random initial weights): the
        registry's ``seed_dependent``. One that does not is evaluated once per task when no
        tuning task has measurement noise (its five seeds would give the same run).
    """

    controller: str
    base: str
    parameters: tuple[Parameter | Choice, ...]
    fixed: Mapping[str, Any] = field(default_factory=dict)
    seeded: bool = True

    def bounds(self) -> dict[str, list[float]]:
        """The initial bounds of the real settings: ``{name: [low, high]}``."""
        return {p.name: [p.low, p.high] for p in self.parameters if isinstance(p, Parameter)}
