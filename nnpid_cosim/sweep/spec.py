"""The sweep spec: its variables and distributions, the parsed :class:`SweepSpec`, and the
parser of the TOML file with its :class:`SpecError`\\ s (file and line, what is accepted).

Also the errors of a sweep that cannot start (:class:`SweepError`), the metric labels of
the tables and figures, and the small value helpers the other modules of the sweep share.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.registry import METRICS
from ..analysis.tables import CONTROLLER_LABELS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "VARIABLES",
    "DISTRIBUTIONS",
    "METRIC_LABELS",
    "DEFAULT_FIGURE_METRICS",
    "SpecError",
    "SweepError",
    "SweepSpec",
    "load_spec",
    "loads_spec",
]


#: Condition variables of a sweep: name -> (unit, description).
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


#: Units of controller settings that have one (for axis labels).
_SETTING_UNITS = {"kp": "V/rad", "ki": "V/(rad s)", "kd": "V s/rad", "u_max": "V"}


_STEP = 1e-3  # communication step and control period (s), architecture.md section 5


_TOP_KEYS = (
    "name",
    "description",
    "controllers",
    "scenarios",
    "seeds",
    "run",
    "fixed",
    "grid",
    "random",
    "summary",
)


_RUN_KEYS = ("t_end", "plant", "fmu", "traces")


_SUMMARY_KEYS = ("metrics", "joints")


_RESERVED_SETTINGS = {
    "seed": "the seed comes from `seeds`",
    "ts": "the control period is the 1 ms communication step",
}


_METRICS = tuple(METRICS)


class SpecError(ValueError):
    """A sweep spec that cannot be used (the message names the file and line)."""


class SweepError(RuntimeError):
    """A sweep that cannot start (a folder in use, a cluster that cannot be reached)."""


class _Locator:
    """Finds the line of a key in the TOML text, for error messages."""

    def __init__(self, text: str, source: str) -> None:
        self.lines = text.splitlines()
        self.source = source

    @staticmethod
    def _dotted(keys: Sequence[str]) -> str:
        parts = [rf"(?:\"{re.escape(k)}\"|'{re.escape(k)}'|{re.escape(k)})" for k in keys]
        return r"\s*\.\s*".join(parts)

    def _header(self, table: Sequence[str]) -> int | None:
        """0-based index of the ``[table]`` header line (-1 for the top level)."""
        if not table:
            return -1
        rx = re.compile(r"^\s*\[\s*" + self._dotted(table) + r"\s*\]")
        return next((i for i, line in enumerate(self.lines) if rx.search(line)), None)

    def line(self, table: Sequence[str], keys: Sequence[str] = ()) -> int | None:
        """1-based line of ``keys`` inside ``[table]`` (a dotted key, a sub-table or an
        inline table); else the table's header; None when neither is found."""
        keys = list(keys)
        for split in range(len(keys), -1, -1):  # [grid.nnpid-ac] q = .., [grid] nnpid-ac.q = ..
            start = self._header(list(table) + keys[:split])
            if start is None:
                continue
            rest = keys[split:]
            if not rest:
                return start + 1 if start >= 0 else None
            patterns = [
                re.compile(r"^\s*" + self._dotted(rest[:n]) + r"\s*(?:=|\.)")
                for n in range(len(rest), 0, -1)
            ]
            for i in range(start + 1, len(self.lines)):
                if re.match(r"^\s*\[", self.lines[i]):
                    break
                if any(p.search(self.lines[i]) for p in patterns):
                    return i + 1
        start = self._header(table)
        return start + 1 if start is not None and start >= 0 else None

    def error(self, message: str, table: Sequence[str] = (), keys: Sequence[str] = ()) -> SpecError:
        line = self.line(table, keys)
        where = f"{self.source}:{line}" if line else self.source
        return SpecError(f"{where}: {message}")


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
    """A parsed sweep spec (see :mod:`nnpid_cosim.sweep` for the file format).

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
    t_end: float = 5.0
    plant: str = "analytical"
    fmu_path: str | None = None
    traces: bool = False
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
        """Unit of a variable ('' when it has none)."""
        if variable in VARIABLES:
            return VARIABLES[variable][0]
        return _SETTING_UNITS.get(variable.split(".", 1)[-1], "")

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
    import inspect

    from ..controllers import CONTROLLERS

    cls = CONTROLLERS[controller][0]
    names: list[str] = []
    for klass in cls.__mro__:
        init = vars(klass).get("__init__")
        if init is None:
            continue
        var_kw = False
        for p in inspect.signature(init).parameters.values():
            if p.kind is p.VAR_KEYWORD:
                var_kw = True
            elif p.name != "self" and p.kind is not p.VAR_POSITIONAL and p.name not in names:
                names.append(p.name)
        if not var_kw:
            break
    return [n for n in names if n not in _RESERVED_SETTINGS]


def _flatten(
    table: Mapping[str, Any], where: str, loc: _Locator, controllers: Sequence[str], leaf: Callable
) -> dict[str, Any]:
    """``{payload: v, nnpid-ac: {q: v}}`` -> ``{payload: v, "nnpid-ac.q": v}``, checked."""
    from ..controllers import CONTROLLERS

    out: dict[str, Any] = {}
    for key, value in table.items():
        if key in VARIABLES:
            out[key] = leaf(key, value, (key,))
            continue
        if key in CONTROLLERS and isinstance(value, Mapping) and not _is_distribution(value):
            if key not in controllers:
                raise loc.error(
                    f"settings of {key!r} given, but {key!r} is not among the controllers "
                    f"({_accepted(controllers)})",
                    (where,),
                    (key,),
                )
            accepted = _setting_names(key)
            for name, sub in value.items():
                if name in _RESERVED_SETTINGS:
                    raise loc.error(
                        f"{key}.{name} cannot be set: {_RESERVED_SETTINGS[name]}",
                        (where,),
                        (key, name),
                    )
                if name not in accepted:
                    raise loc.error(
                        f"unknown setting {name!r} of controller {key!r}; accepted: "
                        f"{_accepted(accepted)}",
                        (where,),
                        (key, name),
                    )
                out[f"{key}.{name}"] = leaf(f"{key}.{name}", sub, (key, name))
            continue
        raise loc.error(
            f"unknown variable {key!r} in [{where}]; accepted: {_accepted(VARIABLES)}, and the "
            f"settings of a listed controller as <controller>.<setting> "
            f"({_accepted(controllers)})",
            (where,),
            (key,),
        )
    return out


def _is_distribution(value: Any) -> bool:
    return isinstance(value, Mapping) and len(value) == 1 and next(iter(value)) in DISTRIBUTIONS


def _check_condition(variable: str, value: Any, fail: Callable[[str], SpecError]) -> float:
    if not _is_number(value) or not math.isfinite(value):
        raise fail(f"{variable} must be a finite number ({VARIABLES[variable][0]}), got {value!r}")
    value = float(value)
    if variable in ("payload", "noise_sigma_deg", "disturbance_duration", "disturbance_start"):
        if value < 0:
            raise fail(f"{variable} must be >= 0 {VARIABLES[variable][0]}, got {value}")
    return value


def loads_spec(
    text: str, source: str = "<string>", base_dir: str | os.PathLike | None = None
) -> SweepSpec:
    """Parse a sweep spec from TOML text.

    Parameters
    ----------
    text : str
        The TOML text (format: the docstring of :mod:`nnpid_cosim.sweep`).
    source : str
        Name used in error messages.
    base_dir : path-like, optional
        Folder that a relative ``[run] fmu`` path is relative to (default: the current one).

    Returns
    -------
    SweepSpec

    Raises
    ------
    SpecError
        For a TOML syntax error, an unknown key or a bad value; the message names the line
        and lists what is accepted.
    """
    from ..controllers import CONTROLLERS, make_controller
    from ..scenarios import PLANTS, SCENARIOS

    loc = _Locator(text, source)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"\(at line (\d+), column (\d+)\)", str(exc))
        where = f"{source}:{m.group(1)}" if m else source
        raise SpecError(f"{where}: TOML syntax error: {exc}") from None

    unknown = [k for k in doc if k not in _TOP_KEYS]
    if unknown:
        raise loc.error(
            f"unknown key {unknown[0]!r}; accepted: {_accepted(_TOP_KEYS)}", (), (unknown[0],)
        )

    def names(key: str, registry: Mapping[str, Any]) -> tuple[str, ...]:
        value = doc.get(key)
        if value is None:
            raise loc.error(f"`{key}` is required: a list of names out of {_accepted(registry)}")
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise loc.error(f"`{key}` must be a non-empty list of names", (), (key,))
        bad = [v for v in value if v not in registry]
        if bad:
            raise loc.error(
                f"unknown {key[:-1]} {bad[0]!r}; accepted: {_accepted(registry)}", (), (key,)
            )
        if len(set(value)) != len(value):
            raise loc.error(f"`{key}` lists a name twice", (), (key,))
        return tuple(value)

    controllers = names("controllers", CONTROLLERS)
    scenarios = names("scenarios", SCENARIOS)

    # seeds
    raw_seeds = doc.get("seeds")
    if raw_seeds is None:
        raise loc.error("`seeds` is required: a list of integers >= 0 or {first = .., count = ..}")
    if isinstance(raw_seeds, Mapping):
        bad = [k for k in raw_seeds if k not in ("first", "count")]
        if bad or not {"first", "count"} <= set(raw_seeds):
            raise loc.error(
                "seeds as a table needs exactly `first` and `count` (integers)", (), ("seeds",)
            )
        first, count = raw_seeds["first"], raw_seeds["count"]
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in (first, count)) or (
            first < 0 or count < 1
        ):
            raise loc.error(
                f"seeds needs integers first >= 0 and count >= 1, got first = "
                f"{first!r}, count = {count!r}",
                (),
                ("seeds",),
            )
        seeds = tuple(range(first, first + count))
    elif isinstance(raw_seeds, list) and raw_seeds:
        if not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in raw_seeds):
            raise loc.error(f"seeds must be integers >= 0, got {raw_seeds!r}", (), ("seeds",))
        if len(set(raw_seeds)) != len(raw_seeds):
            raise loc.error("seeds lists a seed twice", (), ("seeds",))
        seeds = tuple(raw_seeds)
    else:
        raise loc.error(
            f"seeds must be a non-empty list of integers or {{first = .., count = ..}}"
            f", got {raw_seeds!r}",
            (),
            ("seeds",),
        )

    for key in ("name", "description"):
        if key in doc and not isinstance(doc[key], str):
            raise loc.error(f"`{key}` must be a string", (), (key,))
    name = doc.get("name") or (Path(source).stem if source != "<string>" else "sweep")

    # [run]
    run = doc.get("run", {})
    if not isinstance(run, Mapping):
        raise loc.error("`run` must be a table [run]", (), ("run",))
    bad = [k for k in run if k not in _RUN_KEYS]
    if bad:
        raise loc.error(
            f"unknown key {bad[0]!r} in [run]; accepted: {_accepted(_RUN_KEYS)}",
            ("run",),
            (bad[0],),
        )
    t_end = run.get("t_end", 5.0)
    if not _is_number(t_end) or not math.isfinite(t_end) or t_end <= 0:
        raise loc.error(f"t_end must be a number > 0 (s), got {t_end!r}", ("run",), ("t_end",))
    t_end = float(t_end)
    plant = run.get("plant", "analytical")
    if plant not in PLANTS:
        raise loc.error(
            f"unknown plant {plant!r}; accepted: {_accepted(PLANTS)}", ("run",), ("plant",)
        )
    fmu_path = run.get("fmu")
    if fmu_path is not None:
        if not isinstance(fmu_path, str):
            raise loc.error("fmu must be a path (string)", ("run",), ("fmu",))
        if plant != "fmu":
            raise loc.error('fmu is given but plant is not "fmu"', ("run",), ("fmu",))
        path = Path(fmu_path)
        if not path.is_absolute():
            path = Path(base_dir or ".") / path
        if not path.is_file():
            raise loc.error(f"no FMU at {path}", ("run",), ("fmu",))
        fmu_path = str(path.resolve())
    traces = run.get("traces", False)
    if not isinstance(traces, bool):
        raise loc.error("traces must be true or false", ("run",), ("traces",))

    # [fixed], [grid], [random]
    tables = {}
    for key in ("fixed", "grid", "random"):
        value = doc.get(key, {})
        if not isinstance(value, Mapping):
            raise loc.error(f"`{key}` must be a table [{key}]", (), (key,))
        tables[key] = dict(value)

    def fixed_leaf(var: str, value: Any, keys: tuple[str, ...]) -> Any:
        if var in VARIABLES:
            return _check_condition(var, value, lambda m: loc.error(m, ("fixed",), keys))
        return _freeze(value)

    def grid_leaf(var: str, value: Any, keys: tuple[str, ...]) -> tuple[Any, ...]:
        if not isinstance(value, list) or not value:
            raise loc.error(
                f"a grid variable takes a non-empty list of values, got {value!r} for "
                f"{var} (one value for every run goes in [fixed])",
                ("grid",),
                keys,
            )
        if var in VARIABLES:
            values = [
                _check_condition(var, v, lambda m: loc.error(m, ("grid",), keys)) for v in value
            ]
        else:
            values = list(value)
        if len({json.dumps(_jsonable(v), sort_keys=True) for v in values}) != len(values):
            raise loc.error(f"grid variable {var} lists a value twice", ("grid",), keys)
        return tuple(_freeze(v) for v in values)

    random_table = tables["random"]
    samples = random_table.pop("samples", None)
    random_seed = random_table.pop("seed", 0)

    def random_leaf(var: str, value: Any, keys: tuple[str, ...]) -> tuple[str, tuple[Any, ...]]:
        def fail(m: str) -> SpecError:
            return loc.error(m, ("random",), keys)

        if not _is_distribution(value):
            raise fail(
                f"a random variable takes one distribution, e.g. {var} = "
                f"{{ uniform = [low, high] }}; accepted: "
                + "; ".join(f"{k} = {v}" for k, v in DISTRIBUTIONS.items())
            )
        dist, params = next(iter(value.items()))
        if not isinstance(params, list) or not params:
            raise fail(f"{dist} takes a list: {DISTRIBUTIONS[dist]}")
        if dist == "choice":
            if var in VARIABLES:
                params = [_check_condition(var, v, fail) for v in params]
            return dist, tuple(_freeze(v) for v in params)
        if len(params) != 2 or not all(_is_number(v) and math.isfinite(v) for v in params):
            raise fail(f"{dist} takes [low, high] (two finite numbers), got {params!r}")
        low, high = float(params[0]), float(params[1])
        if not low <= high:
            raise fail(f"{dist} needs low <= high, got [{low}, {high}]")
        if dist == "loguniform" and low <= 0:
            raise fail(f"loguniform needs 0 < low, got [{low}, {high}]")
        if var in VARIABLES:
            for v in (low, high):
                _check_condition(var, v, fail)
        return dist, (low, high)

    fixed = _flatten(tables["fixed"], "fixed", loc, controllers, fixed_leaf)
    grid = _flatten(tables["grid"], "grid", loc, controllers, grid_leaf)
    random = _flatten(random_table, "random", loc, controllers, random_leaf)
    for a, b in (("fixed", "grid"), ("fixed", "random"), ("grid", "random")):
        both = [
            v
            for v in {"fixed": fixed, "grid": grid, "random": random}[a]
            if v in {"fixed": fixed, "grid": grid, "random": random}[b]
        ]
        if both:
            raise loc.error(
                f"{both[0]} is in both [{a}] and [{b}]; give it in one of them",
                (b,),
                tuple(both[0].split(".", 1)),
            )
    if random and samples is None:
        raise loc.error("[random] needs `samples`, the number of draws", ("random",))
    if samples is None:
        samples = 1
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise loc.error(
            f"samples must be an integer >= 1, got {samples!r}", ("random",), ("samples",)
        )
    if not isinstance(random_seed, int) or isinstance(random_seed, bool) or random_seed < 0:
        raise loc.error(
            f"seed must be an integer >= 0, got {random_seed!r}", ("random",), ("seed",)
        )
    if not random and samples > 1:
        raise loc.error(
            "samples > 1 without random variables would repeat the same runs",
            ("random",),
            ("samples",),
        )
    # a disturbance given by the spec must fall inside the run
    for table_name, table in (("fixed", fixed), ("grid", grid), ("random", random)):
        if "disturbance_start" in table:
            value = table["disturbance_start"]
            starts = (
                (value,) if table_name == "fixed" else (value if table_name == "grid" else value[1])
            )
            late = [s for s in starts if s >= t_end]
            if late:
                raise loc.error(
                    f"disturbance_start {late[0]} s is not before t_end {t_end} s "
                    "(the pulse would never act)",
                    (table_name,),
                    ("disturbance_start",),
                )

    # controller settings: every value on its own must be accepted by the controller
    for table_name, table in (("fixed", fixed), ("grid", grid), ("random", random)):
        for var, value in table.items():
            ctrl = _owner(var)
            if ctrl is None:
                continue
            setting = var.split(".", 1)[1]
            if table_name == "fixed":
                candidates: Sequence[Any] = (value,)
            elif table_name == "grid":
                candidates = value
            else:
                candidates = value[1]
            base = {k.split(".", 1)[1]: v for k, v in fixed.items() if _owner(k) == ctrl}
            for candidate in candidates:
                try:
                    make_controller(ctrl, seed=0, **{**base, setting: candidate})
                except Exception as exc:  # noqa: BLE001 - reported with the line
                    raise loc.error(
                        f"{var} = {candidate!r} is not accepted by {ctrl}: {exc}",
                        (table_name,),
                        (ctrl, setting),
                    ) from None

    # [summary]
    summary = doc.get("summary", {})
    if not isinstance(summary, Mapping):
        raise loc.error("`summary` must be a table [summary]", (), ("summary",))
    bad = [k for k in summary if k not in _SUMMARY_KEYS]
    if bad:
        raise loc.error(
            f"unknown key {bad[0]!r} in [summary]; accepted: {_accepted(_SUMMARY_KEYS)}",
            ("summary",),
            (bad[0],),
        )
    figure_metrics = summary.get("metrics", list(DEFAULT_FIGURE_METRICS))
    if not isinstance(figure_metrics, list) or not figure_metrics:
        raise loc.error(
            "metrics must be a non-empty list of metric names", ("summary",), ("metrics",)
        )
    bad = [m for m in figure_metrics if m not in _METRICS]
    if bad:
        raise loc.error(
            f"unknown metric {bad[0]!r}; accepted: {_accepted(_METRICS)}",
            ("summary",),
            ("metrics",),
        )
    joints = summary.get("joints", [1, 2, 3, 4])
    if (
        not isinstance(joints, list)
        or not joints
        or not all(isinstance(j, int) and not isinstance(j, bool) and 1 <= j <= 4 for j in joints)
    ):
        raise loc.error(
            f"joints must be a non-empty list out of 1, 2, 3, 4, got {joints!r}",
            ("summary",),
            ("joints",),
        )

    return SweepSpec(
        name=name,
        description=doc.get("description", ""),
        controllers=controllers,
        scenarios=scenarios,
        seeds=seeds,
        t_end=t_end,
        plant=plant,
        fmu_path=fmu_path,
        traces=traces,
        fixed=fixed,
        grid=grid,
        random=random,
        samples=samples,
        random_seed=random_seed,
        figure_metrics=tuple(figure_metrics),
        joints=tuple(sorted(set(joints))),
        text=text,
        source=source,
    )


def load_spec(path: str | os.PathLike) -> SweepSpec:
    """Read a sweep spec file (TOML); see :func:`loads_spec`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(f"{path}: cannot read the spec: {exc.strerror or exc}") from None
    return loads_spec(text, source=str(path), base_dir=path.parent)
