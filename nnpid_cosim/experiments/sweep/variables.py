"""The sweep's vocabulary: the condition variables and random distributions, the parsed
:class:`SweepSpec`, the errors (:class:`SpecError`, :class:`SweepError`), the check of a
condition value against the plant's parameter table, and the small value helpers the
modules of the sweep share. The parser of the TOML file is
:mod:`nnpid_cosim.experiments.sweep.spec`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nnpid_cosim.analysis.registry import METRICS
from nnpid_cosim.analysis.tables import CONTROLLER_LABELS
from nnpid_cosim.constants import DURATION
from nnpid_cosim.errors import NnpidCosimError

__all__ = [
    "VARIABLES",
    "DISTRIBUTIONS",
    "METRIC_LABELS",
    "DEFAULT_FIGURE_METRICS",
    "SpecError",
    "SweepError",
    "SweepSpec",
    "check_condition",
]


VARIABLES: dict[str, tuple[str, str]] = {
    "payload": ("kg", "point mass at the tip"),
    "disturbance_amplitude": ("N m", "torque pulse on every joint"),
    "disturbance_start": ("s", "start of the torque pulse"),
    "disturbance_duration": ("s", "length of the torque pulse"),
    "noise_sigma_deg": ("deg", "standard deviation of the measurement noise"),
}


#: Random distributions of ``[random]``: name -> what its value is.
DISTRIBUTIONS: dict[str, str] = {
    "uniform": "[low, high], uniform",
    "loguniform": "[low, high] with 0 < low, uniform in log",
    "choice": "[v1, v2, ...], each equally likely",
}


#: Axis labels of the metric columns, with units (from the metric registry).
METRIC_LABELS: dict[str, str] = {m.name: m.label for m in METRICS.values()}


#: Metrics drawn in the figures unless ``[summary] metrics`` says otherwise.
DEFAULT_FIGURE_METRICS: tuple[str, ...] = (
    "overshoot_pct",
    "settling_time_s",
    "e_ss_deg",
    "iae_deg_s",
)


_RESERVED_SETTINGS = {
    "seed": "the seed comes from `seeds`",
    "ts": "the control period is the 1 ms communication step",
}


#: The metric columns of the store, the summary and ``[summary] metrics`` (the registry's).
_METRICS = tuple(METRICS)


class SpecError(NnpidCosimError, ValueError):
    """A sweep spec that cannot be used (the message names the file and line)."""


class SweepError(NnpidCosimError, RuntimeError):
    """A sweep that cannot start (a folder in use, a cluster that cannot be reached)."""


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _accepted(names: Iterable[str]) -> str:
    return ", ".join(names)


def _freeze(value: Any) -> Any:
    """Lists (from TOML) -> tuples, so values are hashable."""
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    if isinstance(value, Mapping):
        return tuple(sorted((k, _freeze(v)) for k, v in value.items()))
    return value


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple | list):
        return [_jsonable(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {"__class__": type(value).__name__, **_jsonable(dataclasses.asdict(value))}
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return repr(value)


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep spec (see :mod:`nnpid_cosim.experiments.sweep` for the file format).

    Attributes
    ----------
    name, description : str
        Titles of the summary and figures.
    controllers, scenarios : tuple of str
        Registry names.
    seeds : tuple of int
        Seeds of every combination.
    t_end : float
        Duration of every run (s).
    plant : str
        ``"analytical"`` or ``"fmu"``.
    fmu_path : str or None
        The FMU (absolute) for ``plant="fmu"``; None: the project's RobotArm4.fmu.
    traces : bool
        Write every run's trace.
    mode : str
        How every run is run: ``"normal"`` (the Python master) or ``"accelerated"`` (one
        compiled C loop per run, the same results;
        :func:`nnpid_cosim.experiments.scenarios.run_scenario`).
        Not part of a run's identity (see :class:`~nnpid_cosim.experiments.sweep.RunConfig`).
    fixed : dict
        Variable -> value for every run; controller settings as ``"<controller>.<name>"``.
    grid : dict
        Variable -> tuple of values (every combination).
    random : dict
        Variable -> (distribution, tuple of parameters).
    samples : int
        Number of random draws (1 without ``[random]``).
    random_seed : int
        Seed of the random draws.
    figure_metrics : tuple of str
        Metric columns drawn in the figures.
    joints : tuple of int
        Joints (1-4) in the figures.
    text : str
        The spec's TOML text (copied into the output folder).
    source : str
        Where it came from.
    """

    name: str
    description: str
    controllers: tuple[str, ...]
    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    t_end: float = DURATION
    plant: str = "analytical"
    fmu_path: str | None = None
    traces: bool = False
    mode: str = "auto"
    fixed: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, tuple[Any, ...]] = field(default_factory=dict)
    random: dict[str, tuple[str, tuple[Any, ...]]] = field(default_factory=dict)
    samples: int = 1
    random_seed: int = 0
    figure_metrics: tuple[str, ...] = DEFAULT_FIGURE_METRICS
    joints: tuple[int, ...] = (1, 2, 3, 4)
    text: str = ""
    source: str = "<string>"

    @property
    def swept(self) -> tuple[str, ...]:
        """The variables that differ between runs (grid, then random), in spec order."""
        return tuple(self.grid) + tuple(v for v in self.random if v not in self.grid)

    def variable_unit(self, variable: str) -> str:
        """Unit of a variable ('' when it has none): a condition's from :data:`VARIABLES`, a
        controller setting's from its law
        (:func:`~nnpid_cosim.controllers.registry.setting_units`)."""
        if variable in VARIABLES:
            return VARIABLES[variable][0]
        controller, _, setting = variable.partition(".")
        from nnpid_cosim.controllers.registry import setting_units

        try:  # the unit the controller's law declares for the setting
            return setting_units(controller).get(setting, "")
        except ValueError:  # not a registered controller: the spec check reports it
            return ""

    def variable_label(self, variable: str) -> str:
        """Axis label of a variable, with its unit."""
        unit = self.variable_unit(variable)
        if variable in VARIABLES:
            text = variable.replace("_deg", "").replace("_", " ")
            text = "noise sigma" if variable == "noise_sigma_deg" else text
        else:
            ctrl, name = variable.split(".", 1)
            text = f"{CONTROLLER_LABELS.get(ctrl, ctrl)} {name}"
        return f"{text} ({unit})" if unit else text

    def is_numeric(self, variable: str) -> bool:
        """True when every value the variable can take is a real number."""
        if variable in VARIABLES:
            return True
        values: Iterable[Any]
        if variable in self.grid:
            values = self.grid[variable]
        elif variable in self.random:
            dist, params = self.random[variable]
            values = params if dist == "choice" else (0.0,)
        else:
            values = (self.fixed.get(variable),)
        return all(_is_number(v) for v in values)

    def n_runs(self) -> int:
        """Number of combinations before identical configurations are merged."""
        total = 0
        for ctrl in self.controllers:
            axes = [len(v) for k, v in self.grid.items() if _owner(k) in (None, ctrl)]
            total += math.prod(axes)
        return total * len(self.scenarios) * self.samples * len(self.seeds)


def _owner(variable: str) -> str | None:
    """The controller of a setting variable, None for a condition variable."""
    return None if variable in VARIABLES else variable.split(".", 1)[0]


def _setting_names(controller: str) -> list[str]:
    """Keyword arguments a registered controller accepts (walking **kwargs up the MRO)."""
    from nnpid_cosim.controllers import CONTROLLERS
    from nnpid_cosim.files.tomlfile import keyword_parameters

    names, _, _ = keyword_parameters(CONTROLLERS[controller][0], follow_kwargs=True)
    return [n for n in names if n not in _RESERVED_SETTINGS]


#: The plant parameter behind each condition variable that has one (its accepted range).
_PLANT_PARAMETER = {"payload": "payload"}

#: Lower bounds of the other condition variables: name -> (bound, bound included).
_LOWER_BOUNDS = {
    "noise_sigma_deg": (0.0, True),
    "disturbance_start": (0.0, True),
    "disturbance_duration": (0.0, True),
}


def check_condition(variable: str, value: Any) -> float:
    """A condition variable's value as a float, checked once, where the spec is read.

    ``payload`` must lie in the plant's accepted range (``PARAMETER_TABLE``: [0, 50] kg);
    ``noise_sigma_deg``, ``disturbance_start`` and ``disturbance_duration`` must be >= 0;
    every value must be a finite number. Raises ValueError naming the variable, its unit
    and what is accepted.
    """
    unit = VARIABLES[variable][0]
    if not _is_number(value) or not math.isfinite(value):
        raise ValueError(f"{variable} must be a finite number ({unit}), got {value!r}")
    value = float(value)
    if variable in _PLANT_PARAMETER:
        from nnpid_cosim.plants import PARAMETER_TABLE

        spec = next(s for s in PARAMETER_TABLE if s.name == _PLANT_PARAMETER[variable])
        if not spec.accepts(value):
            raise ValueError(
                f"{variable} = {value:g} {unit} is outside the plant's accepted range "
                f"{spec.range_text()} {unit} ({spec.description})"
            )
    elif variable in _LOWER_BOUNDS:
        bound, _ = _LOWER_BOUNDS[variable]
        if value < bound:
            raise ValueError(f"{variable} must be >= {bound:g} {unit}, got {value:g}")
    return value
