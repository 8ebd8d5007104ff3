"""Sweeps: many closed-loop runs over seeds and conditions, locally or on a Dask cluster.

A sweep spec (TOML) names the controllers and scenarios and what to vary; every
combination is one run, measured with the metrics of ``nnpid-cosim reproduce`` (per joint,
architecture.md section 6)::

    name = "payload"                      # optional: titles of tables and figures
    description = "overshoot against payload"
    controllers = ["pid", "nnpid-ac"]     # registry names (nnpid_cosim.controllers)
    scenarios = ["max-load"]              # scenario names (nnpid_cosim.scenarios)
    seeds = { first = 100, count = 20 }   # or a list: seeds = [100, 101, 102]

    [run]
    t_end = 2.0                           # s (default 5)
    plant = "analytical"                  # or "fmu"
    fmu = "RobotArm4.fmu"                 # optional, relative to the spec file
    traces = false                        # true: DIR/traces/<run_id>.csv per run

    [fixed]                               # one value for every run
    noise_sigma_deg = 0.01
    nnpid-ac.rule = "jia5"                # a controller's setting: <controller>.<name>

    [grid]                                # every combination of these values
    payload = [0.0, 0.5, 1.0, 1.5, 2.0]
    nnpid-ac.q = [1e-6, 1e-5]

    [random]                              # `samples` draws, seeded by `seed`
    samples = 8
    seed = 1
    disturbance_start = { uniform = [1.0, 3.0] }
    nnpid-ac.kappa = { loguniform = [5.0, 50.0] }
    nnpid-ac.time_update = { choice = ["cholesky", "tria"] }

    [summary]
    metrics = ["overshoot_pct", "settling_time_s", "e_ss_deg", "iae_deg_s"]   # figures
    joints = [1, 2, 3, 4]

Variables (:data:`VARIABLES`): ``payload`` (kg), ``disturbance_amplitude`` (N m),
``disturbance_start`` (s), ``disturbance_duration`` (s), ``noise_sigma_deg`` (deg), and the
settings of a listed controller as ``<controller>.<keyword>`` (the keyword arguments of its
class; ``seed`` comes from ``seeds`` and ``ts`` is the 1 ms communication step). A scenario
without a disturbance that is given a disturbance variable gets the default pulse
(-10 N m at 2 s for 50 ms) with those fields replaced. A variable appears in at most one of
``[fixed]``, ``[grid]``, ``[random]``. Random distributions (:data:`DISTRIBUTIONS`):
``uniform = [low, high]``, ``loguniform = [low, high]`` (low > 0) and ``choice = [v, ...]``;
each variable draws from its own stream ``numpy.random.default_rng([seed, crc32(name)])``,
so the draws depend only on the spec. Unknown keys and bad values are :class:`SpecError`\\ s
naming the file and line and listing what is accepted.

Runs: controllers x scenarios x grid combinations (a controller's own settings only for
that controller) x random draws x seeds, in that nesting order (:func:`expand`). Each run
is a :class:`RunConfig` whose ``run_id`` is a hash of its full configuration (controller
name and effective settings, scenario fields, plant, t_end, seed): identical configurations
are one run. :func:`run_config` is the worker; it never raises, and it holds a process-wide
lock, because the compiled plant step keeps its work buffers per process (two runs in two
threads of one process would corrupt each other; measured).

Output folder ``DIR`` (:func:`run_sweep`)::

    DIR/spec.toml              the spec of the latest session
    DIR/results/part-*.parquet 4 rows (joints) per finished run (status ok or diverged),
                               with the run's configuration; each part file is written to a
                               temporary name, fsynced and renamed, so a crash never
                               corrupts earlier results; finished runs are flushed at least
                               every ``flush_seconds`` s
    DIR/failures/part-*.parquet one row per failed attempt: configuration, error, traceback
    DIR/traces/<run_id>.csv    with ``traces = true``: t (s), r1..r4, q1..q4 (deg), u1..u4 (V)
    DIR/summary.csv, summary_overall.csv, summary.md, figures/*.png, sweep.json

``resume=True`` runs exactly the runs of the spec whose ``run_id`` is not in ``results/``
(a run that failed before is tried again); nothing is duplicated or lost, also when the
master was killed (runs not flushed yet are simply run again) or workers died (the local
pool is restarted; Dask reschedules). A run in flight when a worker process died three
times is recorded as failed.

Engines: ``jobs=1`` runs in this process; ``jobs > 1`` a pool of spawned processes;
``scheduler="tcp://host:8786"`` an existing Dask distributed cluster (start its workers with
``--nthreads 1``: runs in one worker process are serialised anyway). The results are the
same bit for bit, whichever engine ran them.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import itertools
import json
import math
import os
import re
import socket
import sys
import threading
import time
import traceback
import zlib
from collections import Counter, deque
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from .analysis.tables import CONTROLLER_LABELS, METRIC_COLUMNS
from .experiments import RunSpec, metrics_rows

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
    "RunConfig",
    "RunResult",
    "SweepResult",
    "load_spec",
    "loads_spec",
    "expand",
    "run_config",
    "code_version",
    "ResultStore",
    "run_sweep",
    "percentile",
    "summarize_sweep",
    "summary_markdown",
    "write_summary",
    "sweep_figures",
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

#: Axis labels of the metric columns, with units.
METRIC_LABELS: dict[str, str] = {
    "e_ss_deg": "steady-state error e_ss (deg)",
    "peak_time_s": "peak time Tp (s)",
    "settling_time_s": "2 % settling time Ts (s)",
    "overshoot_pct": "overshoot %OS (%)",
    "rise_time_s": "10-90 % rise time Tr (s)",
    "iae_deg_s": "IAE (deg s)",
    "max_abs_u_V": "peak |u| (V)",
    "saturated_frac": "time at the 5 V limit (fraction of the run)",
}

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
_METRICS = tuple(METRIC_COLUMNS)


class SpecError(ValueError):
    """A sweep spec that cannot be used (the message names the file and line)."""


class SweepError(RuntimeError):
    """A sweep that cannot start (a folder in use, a cluster that cannot be reached)."""


# ============================================================================================
# the spec
# ============================================================================================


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


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep spec (see the module docstring for the file format).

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

    from .controllers import CONTROLLERS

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
    from .controllers import CONTROLLERS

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
        The TOML text (format: module docstring).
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
    from .controllers import CONTROLLERS, make_controller
    from .scenarios import PLANTS, SCENARIOS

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


# ============================================================================================
# runs
# ============================================================================================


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
class RunConfig:
    """One run of a sweep: everything that determines its result.

    Attributes
    ----------
    controller, scenario : str
        Registry names.
    seed : int
        Seed of the controller's initial weights and of the measurement noise.
    plant : str
        ``"analytical"`` or ``"fmu"``.
    t_end : float
        Duration (s).
    payload : float
        Tip mass (kg).
    disturbance_amplitude, disturbance_start, disturbance_duration : float or None
        The torque pulse (N m, s, s); None when the run has none.
    noise_sigma_deg : float
        Measurement noise (deg).
    controller_options : tuple of (name, value)
        Settings that replace the registered controller's (sorted by name).
    controller_settings : tuple of (name, value)
        The controller's effective settings (stored ones updated by the options), in the
        identity so that retuned stored settings make new runs.
    q0, q_ref : tuple of float
        Initial and reference pose (rad), the scenario's.
    fmu_path : str or None
        The FMU for ``plant="fmu"`` (not in the identity; its content hash is).
    fmu_sha256 : str or None
        SHA-256 of the FMU file.
    sample : int
        Index of the random draw (-1 without ``[random]``); not in the identity.
    """

    controller: str
    scenario: str
    seed: int
    plant: str = "analytical"
    t_end: float = 5.0
    payload: float = 0.0
    disturbance_amplitude: float | None = None
    disturbance_start: float | None = None
    disturbance_duration: float | None = None
    noise_sigma_deg: float = 0.0
    controller_options: tuple[tuple[str, Any], ...] = ()
    controller_settings: tuple[tuple[str, Any], ...] = ()
    q0: tuple[float, ...] = ()
    q_ref: tuple[float, ...] = ()
    fmu_path: str | None = None
    fmu_sha256: str | None = None
    sample: int = -1

    def identity(self) -> dict[str, Any]:
        """The configuration that determines the result (JSON-able)."""
        disturbance = None
        if self.disturbance_amplitude is not None:
            disturbance = {
                "amplitude_N_m": self.disturbance_amplitude,
                "start_s": self.disturbance_start,
                "duration_s": self.disturbance_duration,
            }
        return _jsonable(
            {
                "controller": self.controller,
                "controller_settings": dict(self.controller_settings),
                "scenario": self.scenario,
                "payload_kg": self.payload,
                "disturbance": disturbance,
                "noise_sigma_deg": self.noise_sigma_deg,
                "q0_rad": self.q0,
                "q_ref_rad": self.q_ref,
                "plant": self.plant,
                "fmu_sha256": self.fmu_sha256,
                "t_end_s": self.t_end,
                "step_s": _STEP,
                "seed": self.seed,
            }
        )

    def config_json(self) -> str:
        """The identity as canonical JSON (sorted keys, no spaces)."""
        return json.dumps(self.identity(), sort_keys=True, separators=(",", ":"))

    @property
    def run_id(self) -> str:
        """16 hex digits of the SHA-256 of :meth:`config_json`."""
        return hashlib.sha256(self.config_json().encode()).hexdigest()[:16]

    def scenario_object(self) -> Any:
        """The :class:`~nnpid_cosim.scenarios.Scenario` of this run."""
        from .scenarios import TorqueDisturbance, with_overrides

        disturbance = None
        if self.disturbance_amplitude is not None:
            disturbance = TorqueDisturbance(
                float(self.disturbance_amplitude),
                float(self.disturbance_start),
                float(self.disturbance_duration),
            )
        return with_overrides(
            self.scenario,
            payload=self.payload,
            disturbance=disturbance,
            noise_sigma_deg=self.noise_sigma_deg,
        )

    def label(self) -> str:
        return f"{self.scenario}/{self.controller} seed {self.seed} [{self.run_id[:8]}]"


def _random_draws(spec: SweepSpec) -> list[dict[str, Any]]:
    """``spec.samples`` dicts variable -> value; each variable has its own seeded stream."""
    draws: list[dict[str, Any]] = [{} for _ in range(spec.samples)]
    for var, (dist, params) in spec.random.items():
        rng = np.random.default_rng([spec.random_seed, zlib.crc32(var.encode())])
        if dist == "choice":
            picks = rng.integers(0, len(params), size=spec.samples)
            values = [params[int(i)] for i in picks]
        else:
            u = rng.random(spec.samples)
            low, high = params
            if dist == "uniform":
                values = [low + float(x) * (high - low) for x in u]
            else:
                a, b = math.log(low), math.log(high)
                values = [min(max(math.exp(a + float(x) * (b - a)), low), high) for x in u]
        for i, v in enumerate(values):
            draws[i][var] = v
    return draws


def _file_sha256(path: str | os.PathLike) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def expand(spec: SweepSpec) -> list[RunConfig]:
    """Every run of a spec, in order; identical configurations appear once.

    Nesting: controllers, scenarios, grid combinations (condition variables, then the
    controller's settings, each in spec order), random draws, seeds.
    """
    from .controllers import controller_settings
    from .scenarios import TorqueDisturbance, get_scenario

    fmu_path, fmu_sha = spec.fmu_path, None
    if spec.plant == "fmu":
        if fmu_path is None:
            from .fmus import ensure_fmu

            fmu_path = str(Path(ensure_fmu()).resolve())
        fmu_sha = _file_sha256(fmu_path)
    draws = _random_draws(spec)
    sampled = bool(spec.random)
    out: list[RunConfig] = []
    seen: set[str] = set()
    for ctrl in spec.controllers:
        stored = controller_settings(ctrl)
        axes = [(k, v) for k, v in spec.grid.items() if _owner(k) in (None, ctrl)]
        for scen_name in spec.scenarios:
            base = get_scenario(scen_name)
            for combo in itertools.product(*(v for _, v in axes)):
                for index, draw in enumerate(draws):
                    values: dict[str, Any] = {
                        **spec.fixed,
                        **dict(zip([k for k, _ in axes], combo, strict=True)),
                        **draw,
                    }
                    cond = {
                        "payload": base.payload,
                        "noise_sigma_deg": base.noise_sigma_deg,
                    }
                    dist = base.disturbance
                    if any(k.startswith("disturbance_") for k in values):
                        dist = dist or TorqueDisturbance()
                    for var in VARIABLES:
                        if var in values:
                            cond[var] = float(values[var])
                    if dist is not None:
                        amp = cond.get("disturbance_amplitude", dist.amplitude)
                        start = cond.get("disturbance_start", dist.start)
                        duration = cond.get("disturbance_duration", dist.duration)
                    else:
                        amp = start = duration = None
                    options = {
                        k.split(".", 1)[1]: v for k, v in values.items() if _owner(k) == ctrl
                    }
                    settings = {**stored, **options}
                    for seed in spec.seeds:
                        config = RunConfig(
                            controller=ctrl,
                            scenario=scen_name,
                            seed=int(seed),
                            plant=spec.plant,
                            t_end=spec.t_end,
                            payload=float(cond["payload"]),
                            disturbance_amplitude=None if amp is None else float(amp),
                            disturbance_start=None if start is None else float(start),
                            disturbance_duration=None if duration is None else float(duration),
                            noise_sigma_deg=float(cond["noise_sigma_deg"]),
                            controller_options=tuple(sorted(options.items())),
                            controller_settings=tuple(
                                sorted((k, _freeze(v)) for k, v in settings.items())
                            ),
                            q0=tuple(base.q0),
                            q_ref=tuple(base.q_ref),
                            fmu_path=fmu_path,
                            fmu_sha256=fmu_sha,
                            sample=index if sampled else -1,
                        )
                        run_id = config.run_id
                        if run_id not in seen:
                            seen.add(run_id)
                            out.append(config)
    return out


@dataclass
class RunResult:
    """What a worker hands back for one run.

    Attributes
    ----------
    config : RunConfig
        The run.
    status : str
        ``"ok"``, ``"diverged"`` (kept, metrics NaN) or ``"failed"`` (no metrics).
    rows : list of dict
        Four rows (joints 1-4): ``joint``, the metric columns, ``diverged``.
    error : str or None
        What stopped a diverged run, or the failure.
    traceback : str or None
        Traceback of a failure that raised.
    detail : str or None
        JSON error record of a run stopped part-way by a failing block (block, port, time).
    wall_time_s : float
        Wall-clock time of the run (s).
    worker : str
        ``host:pid`` of the process that ran it.
    code_version : str
        :func:`code_version` of the process that ran it.
    trace : ndarray or None
        ``(N, 13)``: t (s), r (deg), q (deg), u (V), when asked for.
    """

    config: RunConfig
    status: str
    rows: list[dict[str, Any]] = field(default_factory=list)
    error: str | None = None
    traceback: str | None = None
    detail: str | None = None
    wall_time_s: float = 0.0
    worker: str = ""
    code_version: str = ""
    trace: np.ndarray | None = None


#: One run at a time per process: the compiled plant step keeps its buffers per process.
_RUN_LOCK = threading.Lock()


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


_CODE_VERSION: str | None = None


def code_version() -> str:
    """16 hex digits identifying the code that computes a run's result.

    SHA-256 of the package's sources (``*.py``, ``*.c``, ``*.h`` of ``nnpid_cosim`` and
    its mapped ``plants``, ``analysis``, ``fmus``; build folders excluded) and of the
    versions of Python, numpy, scipy and casadi. Not part of a run's identity (editing a
    comment would otherwise invalidate a sweep) but stored with every row, so that results
    of different code are visible (:func:`write_summary` warns).
    """
    global _CODE_VERSION
    if _CODE_VERSION is None:
        import importlib
        import platform

        digest = hashlib.sha256()
        for name in (
            "nnpid_cosim",
            "nnpid_cosim.plants",
            "nnpid_cosim.analysis",
            "nnpid_cosim.fmus",
        ):
            with contextlib.suppress(ImportError):
                for folder in importlib.import_module(name).__path__:
                    base = Path(folder)
                    files = [
                        f
                        for f in base.rglob("*")
                        if f.suffix in (".py", ".c", ".h")
                        and "build" not in f.relative_to(base).parts[:-1]
                        and "__pycache__" not in f.parts
                    ]
                    for f in sorted(files):
                        digest.update(f"{name}/{f.relative_to(base).as_posix()}\0".encode())
                        digest.update(f.read_bytes())
        versions = [platform.python_version()]
        for module in ("numpy", "scipy", "casadi"):
            with contextlib.suppress(ImportError):
                versions.append(f"{module} {importlib.import_module(module).__version__}")
        digest.update("; ".join(versions).encode())
        _CODE_VERSION = digest.hexdigest()[:16]
    return _CODE_VERSION


def run_config(config: RunConfig, with_trace: bool = False) -> RunResult:
    """Run one configuration and measure it (the worker of every engine; never raises).

    Parameters
    ----------
    config : RunConfig
        The run.
    with_trace : bool
        Also return the sampled trace.

    Returns
    -------
    RunResult
        ``status="failed"`` with the error and traceback when the run raised.
    """
    from .scenarios import run_scenario

    with _RUN_LOCK:
        start = time.perf_counter()
        try:
            run = run_scenario(
                config.scenario_object(),
                config.controller,
                plant=config.plant,
                seed=config.seed,
                t_end=config.t_end,
                step=_STEP,
                fmu_path=config.fmu_path,
                controller_options=dict(config.controller_options),
            )
            trace = None
            if with_trace:
                trace = np.column_stack([run.time, np.degrees(run.r), np.degrees(run.q), run.u])
            if getattr(run, "failed", False):  # a block failed part-way: no metrics
                record = getattr(run, "error_record", None)
                return RunResult(
                    config, "failed", [], error=run.error,
                    detail=None if record is None else json.dumps(_jsonable(record)),
                    wall_time_s=time.perf_counter() - start, worker=_worker_name(),
                    code_version=code_version(), trace=trace,
                )  # fmt: skip
            spec = RunSpec(
                config.scenario,
                config.controller,
                config.seed,
                plant=config.plant,
                t_end=config.t_end,
            )
            rows = [
                {
                    "joint": int(r["joint"]),
                    **{m: float(r[m]) for m in _METRICS},
                    "diverged": bool(r["diverged"]),
                }
                for r in metrics_rows(run, spec)
            ]
            return RunResult(
                config,
                "diverged" if run.diverged else "ok",
                rows,
                error=run.error,
                wall_time_s=time.perf_counter() - start,
                worker=_worker_name(),
                code_version=code_version(),
                trace=trace,
            )
        except Exception as exc:  # noqa: BLE001 - a failed run is recorded, the sweep goes on
            return RunResult(
                config,
                "failed",
                [],
                error=f"{type(exc).__name__}: {exc}",
                traceback=traceback.format_exc(),
                wall_time_s=time.perf_counter() - start,
                worker=_worker_name(),
                code_version=code_version(),
            )


def _failed(config: RunConfig, error: str) -> RunResult:
    return RunResult(config, "failed", [], error=error, worker="(master)")


# ============================================================================================
# the results store
# ============================================================================================


def _pyarrow() -> tuple[Any, Any]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:  # pragma: no cover - pyarrow is a dependency of the sweep
        raise SweepError("the sweep's results store needs pyarrow: pip install pyarrow") from None
    return pa, pq


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


class ResultStore:
    """Parquet part files in ``DIR/results`` (finished runs) and ``DIR/failures``.

    Rows are buffered and written by :meth:`flush` as one part file per call: written to a
    temporary name, fsynced, then renamed, so a part file is either complete or absent.

    Parameters
    ----------
    root : path-like
        The sweep's output folder.
    setting_columns : sequence of str
        Columns of the swept controller settings (``"<controller>.<name>"``).
    numeric : mapping of str to bool
        Per setting column: stored as float64 (True) or as JSON text (False).
    """

    def __init__(
        self,
        root: str | os.PathLike,
        setting_columns: Sequence[str] = (),
        numeric: Mapping[str, bool] | None = None,
    ) -> None:
        self.root = Path(root)
        self.results_dir = self.root / "results"
        self.failures_dir = self.root / "failures"
        self.setting_columns = tuple(setting_columns)
        self.numeric = dict(numeric or {})
        self._rows: list[dict[str, Any]] = []
        self._failures: list[dict[str, Any]] = []
        self._counter = 0
        for folder in (self.results_dir, self.failures_dir):
            folder.mkdir(parents=True, exist_ok=True)

    def recover(self) -> list[Path]:
        """Clean up after a crash (only while holding the folder, as :func:`run_sweep` does).

        Deletes temporary files of writes that never finished and renames part files that
        cannot be read (e.g. after a disk error) to ``*.parquet.unreadable``, so that their
        runs count as not done and are run again. Returns the files set aside.
        """
        _, pq = _pyarrow()
        set_aside = []
        for folder in (self.results_dir, self.failures_dir):
            for leftover in folder.glob("*.tmp"):
                leftover.unlink()
            for part in self._parts(folder):
                try:
                    pq.read_schema(part)
                except Exception:  # noqa: BLE001 - any unreadable file is set aside
                    bad = part.with_suffix(".parquet.unreadable")
                    os.replace(part, bad)
                    set_aside.append(bad)
        return set_aside

    # ---- reading --------------------------------------------------------------------------

    @staticmethod
    def _parts(folder: Path) -> list[Path]:
        return sorted(folder.glob("part-*.parquet"))

    def _read_parts(self, folder: Path, columns: Sequence[str] | None = None) -> list[Any]:
        pa, pq = _pyarrow()
        tables = []
        for part in self._parts(folder):
            try:
                tables.append(pq.read_table(part, columns=columns))
            except (OSError, pa.ArrowInvalid) as exc:  # its runs count as not done
                print(f"sweep: skipped the unreadable {part}: {exc}", file=sys.stderr)
        return tables

    def has_data(self) -> bool:
        """True when the folder holds results or failures of an earlier session."""
        return bool(self._parts(self.results_dir) or self._parts(self.failures_dir))

    def done_ids(self) -> set[str]:
        """Run ids with their rows in ``results/``."""
        done: set[str] = set()
        for table in self._read_parts(self.results_dir, columns=["run_id"]):
            done.update(table.column("run_id").to_pylist())
        return done

    def code_versions(self) -> set[str]:
        """The :func:`code_version` values of the stored results."""
        versions: set[str] = set()
        for part in self._parts(self.results_dir):
            _, pq = _pyarrow()
            if "code_version" in pq.read_schema(part).names:
                versions.update(
                    pq.read_table(part, columns=["code_version"])["code_version"]
                    .unique()
                    .to_pylist()
                )
        return versions

    def read_results(self) -> Any:
        """Every stored result row as one ``pyarrow.Table`` (None when there is none)."""
        return self._concat(self._read_parts(self.results_dir))

    def read_failures(self) -> Any:
        """Every recorded failed attempt as one ``pyarrow.Table`` (None when there is none)."""
        return self._concat(self._read_parts(self.failures_dir))

    @staticmethod
    def _concat(tables: list[Any]) -> Any:
        if not tables:
            return None
        pa, _ = _pyarrow()
        return pa.concat_tables(tables, promote_options="default")

    # ---- writing --------------------------------------------------------------------------

    def _config_row(self, config: RunConfig) -> dict[str, Any]:
        options = dict(config.controller_options)
        row: dict[str, Any] = {
            "run_id": config.run_id,
            "controller": config.controller,
            "scenario": config.scenario,
            "plant": config.plant,
            "t_end": config.t_end,
            "seed": config.seed,
            "sample": config.sample,
            "payload": config.payload,
            "disturbance_amplitude": config.disturbance_amplitude,
            "disturbance_start": config.disturbance_start,
            "disturbance_duration": config.disturbance_duration,
            "noise_sigma_deg": config.noise_sigma_deg,
            "controller_options": json.dumps(_jsonable(options), sort_keys=True),
        }
        for column in self.setting_columns:
            ctrl, name = column.split(".", 1)
            value = options.get(name) if ctrl == config.controller else None
            if value is not None and not self.numeric.get(column, False):
                value = json.dumps(_jsonable(value))
            elif value is not None:
                value = float(value)
            row[column] = value
        return row

    def add(self, result: RunResult) -> None:
        """Buffer a finished run (or a failure) for the next :meth:`flush`."""
        base = self._config_row(result.config)
        common = {
            "status": result.status,
            "error": result.error,
            "wall_time_s": float(result.wall_time_s),
            "worker": result.worker,
            "code_version": result.code_version,
            "config_json": result.config.config_json(),
        }
        if result.status == "failed":
            self._failures.append(
                {
                    **base,
                    **common,
                    "traceback": result.traceback,
                    "detail": result.detail,
                    "finished_at": time.time(),
                }
            )
            return
        for row in result.rows:
            self._rows.append({**base, **row, **common})

    @property
    def pending(self) -> int:
        """Buffered rows not written yet."""
        return len(self._rows) + len(self._failures)

    def _schema(self, failures: bool) -> Any:
        pa, _ = _pyarrow()
        fields = [
            ("run_id", pa.string()),
            ("controller", pa.string()),
            ("scenario", pa.string()),
            ("plant", pa.string()),
            ("t_end", pa.float64()),
            ("seed", pa.int64()),
            ("sample", pa.int64()),
        ]
        fields += [(v, pa.float64()) for v in VARIABLES]
        fields += [("controller_options", pa.string())]
        fields += [
            (c, pa.float64() if self.numeric.get(c) else pa.string()) for c in self.setting_columns
        ]
        if not failures:
            fields += [("joint", pa.int64())] + [(m, pa.float64()) for m in _METRICS]
            fields += [("diverged", pa.bool_())]
        fields += [
            ("status", pa.string()),
            ("error", pa.string()),
            ("wall_time_s", pa.float64()),
            ("worker", pa.string()),
            ("code_version", pa.string()),
            ("config_json", pa.string()),
        ]
        if failures:
            fields += [
                ("traceback", pa.string()),
                ("detail", pa.string()),
                ("finished_at", pa.float64()),
            ]
        return pa.schema(fields)

    def _write(self, folder: Path, rows: list[dict[str, Any]], failures: bool) -> None:
        pa, pq = _pyarrow()
        table = pa.Table.from_pylist(rows, schema=self._schema(failures))
        self._counter += 1
        name = f"part-{time.time_ns():020d}-{os.getpid()}-{self._counter:06d}.parquet"
        tmp = folder / (name + ".tmp")
        with open(tmp, "wb") as handle:
            pq.write_table(table, handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, folder / name)
        _fsync_dir(folder)

    def flush(self) -> None:
        """Write the buffered rows as new part files (nothing when the buffer is empty)."""
        if self._rows:
            self._write(self.results_dir, self._rows, failures=False)
            self._rows = []
        if self._failures:
            self._write(self.failures_dir, self._failures, failures=True)
            self._failures = []


def _store_for(root: Path, spec: SweepSpec) -> ResultStore:
    settings = [v for v in spec.swept if _owner(v) is not None]
    return ResultStore(root, settings, {v: spec.is_numeric(v) for v in settings})


def _write_trace(root: Path, result: RunResult) -> None:
    from .scenarios import ScenarioRun

    path = root / "traces" / f"{result.config.run_id}.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".csv.tmp")
    header = ",".join(ScenarioRun.TRACE_COLUMNS)
    np.savetxt(tmp, result.trace, fmt="%.10g", delimiter=",", header=header, comments="")
    os.replace(tmp, path)


# ============================================================================================
# engines
# ============================================================================================


def _ignore_sigint() -> None:  # pragma: no cover - runs in the pool's processes
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _Interrupt:
    """Ctrl-C during a sweep: the first stops starting runs and lets the running ones finish
    (they are stored); a second raises KeyboardInterrupt (they are abandoned).

    Installed only in the main thread and where SIGINT has Python's default handler.
    """

    def __init__(self, stream: Any = None) -> None:
        self.requested = False
        self.stream = stream
        self._previous: Any = None

    def __enter__(self) -> _Interrupt:
        import signal

        if (
            threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler
        ):
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print("\ninterrupted: finishing the runs in progress, then stopping (Ctrl-C again to "
              "abandon them)", file=self.stream or sys.stderr, flush=True)  # fmt: skip

    def __exit__(self, *exc: Any) -> None:
        import signal

        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def _mp_context() -> Any:
    """A fork server that has imported the simulation code (POSIX), else spawn.

    Workers forked from it start in milliseconds instead of importing numpy, scipy and
    casadi again (seconds each), which also makes restarting a broken pool cheap. The fork
    server is a single-threaded process of its own, so forking it is safe.
    """
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():  # pragma: no cover
        return get_context("spawn")
    context = get_context("forkserver")
    with contextlib.suppress(Exception):
        context.set_forkserver_preload(["nnpid_cosim.sweep", "nnpid_cosim.scenarios"])
    return context


def _serial_results(
    configs: Sequence[RunConfig], with_trace: bool, stop: _Interrupt
) -> Iterator[RunResult]:
    for config in configs:
        if stop.requested:
            return
        yield run_config(config, with_trace)


def _pool_results(
    configs: Sequence[RunConfig],
    jobs: int,
    with_trace: bool,
    stop: _Interrupt,
    max_strikes: int = 3,
) -> Iterator[RunResult]:
    """Results from a pool of ``jobs`` spawned processes, restarted when a worker dies.

    At most ``2 * jobs`` runs are in flight. When the pool breaks (a worker process died)
    the runs in flight get a strike each and go back in the queue; a run with
    ``max_strikes`` strikes is reported as failed. After ``stop.requested`` the queued runs
    are dropped and the running ones finish.
    """
    queue = deque(configs)
    strikes: Counter[str] = Counter()
    window = 2 * jobs
    while queue and not stop.requested:
        pool = ProcessPoolExecutor(
            max_workers=jobs, mp_context=_mp_context(), initializer=_ignore_sigint
        )
        inflight: dict[Future, RunConfig] = {}
        broken = False
        try:
            while not broken and (inflight or (queue and not stop.requested)):
                if stop.requested:  # drop what has not started; let the rest finish
                    for future in [f for f in inflight if f.cancel()]:
                        del inflight[future]
                    if not inflight:
                        break
                while queue and len(inflight) < window and not stop.requested:
                    config = queue.popleft()
                    inflight[pool.submit(run_config, config, with_trace)] = config
                finished, _ = wait(inflight, timeout=0.5, return_when=FIRST_COMPLETED)
                for future in finished:
                    exc = future.exception()
                    if isinstance(exc, BrokenProcessPool):
                        broken = True  # handled with the others below
                        continue
                    config = inflight.pop(future)
                    if exc is None:
                        yield future.result()
                    else:  # e.g. the result could not be pickled
                        yield _failed(config, f"{type(exc).__name__}: {exc}")
            if broken:
                requeue = []
                for future, config in inflight.items():
                    if future.done() and not future.cancelled() and future.exception() is None:
                        yield future.result()  # finished before the pool broke
                    else:
                        requeue.append(config)
                for config in reversed(requeue):
                    strikes[config.run_id] += 1
                    if strikes[config.run_id] >= max_strikes:
                        yield _failed(
                            config,
                            f"a worker process died while this run was in flight, "
                            f"{max_strikes} times",
                        )
                    else:
                        queue.appendleft(config)
                inflight.clear()
        finally:
            pool.shutdown(wait=not broken, cancel_futures=True)


def _dask_results(
    configs: Sequence[RunConfig],
    scheduler: Any,
    with_trace: bool,
    lost: list[RunConfig],
    stop: _Interrupt,
) -> Iterator[RunResult]:
    """Results from a Dask distributed cluster (``scheduler``: address or ``Client``).

    Runs whose futures are lost (cancelled, the cluster went away) are appended to
    ``lost``; a run that killed its workers too often (``KilledWorker``) is a failure.
    After ``stop.requested`` the runs not finished are cancelled.
    """
    try:
        from distributed import Client, as_completed
    except ImportError:  # pragma: no cover - dask is an optional dependency
        raise SweepError(
            "--scheduler needs dask and distributed: pip install dask distributed"
        ) from None
    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler, timeout="20s", set_as_default=False) if own else scheduler
    except OSError as exc:
        raise SweepError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    try:
        futures = client.map(
            run_config,
            list(configs),
            with_trace=with_trace,
            key=[f"nnpid-sweep-{c.run_id}" for c in configs],
        )
        by_key = {f.key: c for f, c in zip(futures, configs, strict=True)}
        pending = set(futures)
        try:
            for future in as_completed(futures, loop=client.loop):
                pending.discard(future)
                config = by_key[future.key]
                if future.status == "finished":
                    result = future.result()
                elif future.status == "error":
                    exc = future.exception()
                    if type(exc).__name__ == "KilledWorker":
                        result = _failed(config, f"KilledWorker: {exc}")
                    else:
                        result = _failed(config, f"{type(exc).__name__}: {exc}")
                else:  # cancelled or lost with the cluster
                    lost.append(config)
                    future.release()
                    continue
                future.release()
                yield result
                if stop.requested:
                    break
        finally:
            if pending:
                client.cancel(list(pending))
    finally:
        if own:
            client.close()


def _engine_name(jobs: int, scheduler: Any) -> str:
    if scheduler is not None:
        return f"dask ({scheduler if isinstance(scheduler, str) else 'client'})"
    return "in process" if jobs == 1 else f"local pool ({jobs} processes)"


# ============================================================================================
# progress
# ============================================================================================


def _hms(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class _Progress:
    """A bar with the rate and time left on a terminal; plain lines (every ``interval`` s)
    otherwise."""

    def __init__(self, total: int, stream: Any = None, interval: float = 10.0) -> None:
        self.total = total
        self.done = 0
        self.counts: Counter[str] = Counter()
        self.start = time.perf_counter()
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = interval
        self.last = -math.inf

    def text(self) -> str:
        elapsed = time.perf_counter() - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else math.inf
        extra = ", ".join(f"{self.counts[k]} {k}" for k in ("diverged", "failed") if self.counts[k])
        return (
            f"{self.done}/{self.total} runs {100 * self.done / max(self.total, 1):5.1f}% "
            f"{rate:6.2f} runs/s, elapsed {_hms(elapsed)}, left {_hms(left)}"
            + (f" ({extra})" if extra else "")
        )

    def update(self, result: RunResult) -> None:
        self.done += 1
        self.counts[result.status] += 1
        now = time.perf_counter()
        if self.tty:
            width = 30
            filled = int(width * self.done / max(self.total, 1))
            bar = "#" * filled + "." * (width - filled)
            self.stream.write(f"\r[{bar}] {self.text()}"[:160].ljust(100))
            if self.done == self.total:
                self.stream.write("\n")
        elif self.done == self.total or now - self.last >= self.interval or self.done == 1:
            self.stream.write(self.text() + "\n")
            self.last = now
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self.done != self.total:
            self.stream.write("\n")
            self.stream.flush()


# ============================================================================================
# the sweep
# ============================================================================================


@dataclass
class SweepResult:
    """What a session of :func:`run_sweep` did.

    Attributes
    ----------
    configs : list of RunConfig
        Every run of the spec.
    skipped : int
        Runs already in the store (resume).
    results : list of RunResult
        Runs finished in this session (without traces).
    lost : list of RunConfig
        Runs the cluster lost (not recorded; run them with ``resume=True``).
    interrupted : bool
        Stopped by Ctrl-C (finished runs are stored).
    wall_time_s : float
        Duration of the session (s).
    engine : str
        What ran the runs.
    files : dict
        Summary files written: name -> path.
    """

    configs: list[RunConfig]
    skipped: int
    results: list[RunResult]
    lost: list[RunConfig]
    interrupted: bool
    wall_time_s: float
    engine: str
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def failures(self) -> list[RunResult]:
        return [r for r in self.results if r.status == "failed"]

    @property
    def diverged(self) -> list[RunResult]:
        return [r for r in self.results if r.status == "diverged"]

    @property
    def complete(self) -> bool:
        """Every run of the spec is in the store."""
        ok = sum(r.status != "failed" for r in self.results)
        return self.skipped + ok == len(self.configs)


@contextlib.contextmanager
def _folder_lock(root: Path) -> Iterator[None]:
    """One sweep session per folder at a time (an flock on ``DIR/.sweep.lock``)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock
        yield
        return
    handle = open(root / ".sweep.lock", "a+")  # noqa: SIM115 - held for the session
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise SweepError(f"{root} is in use by another sweep session") from None
        yield
    finally:
        handle.close()


def run_sweep(
    spec: SweepSpec,
    out_dir: str | os.PathLike,
    *,
    jobs: int | None = None,
    scheduler: Any = None,
    resume: bool = False,
    progress: bool = True,
    stream: Any = None,
    on_result: Callable[[RunResult], None] | None = None,
    flush_seconds: float = 5.0,
    summary: bool = True,
) -> SweepResult:
    """Run every run of a spec not yet in ``out_dir``'s store; write the summary.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    out_dir : path-like
        Output folder (created); see the module docstring for its contents.
    jobs : int, optional
        Local worker processes (default: all cores); 1 runs in this process. The workers
        are started like ``spawn`` starts them (from a fork server on POSIX), so a script
        that calls this with ``jobs > 1`` needs the ``if __name__ == "__main__":`` guard.
    scheduler : str or distributed.Client, optional
        A Dask scheduler address (``"tcp://host:8786"``) or client: run there instead.
    resume : bool
        Continue a sweep in ``out_dir``; without it a folder with results is an error.
    progress : bool
        Show progress on ``stream`` (default stderr).
    stream : file-like, optional
        Where the progress goes.
    on_result : callable, optional
        Called with each :class:`RunResult` as it is accepted (after buffering it).
    flush_seconds : float
        Finished runs are written to the store at least this often (s); at most this much
        work is run again after the master process is killed.
    summary : bool
        Write the summary tables and figures at the end.

    Returns
    -------
    SweepResult
        Also after Ctrl-C (``interrupted``): the finished runs are stored.

    Raises
    ------
    SweepError
        The folder holds results and ``resume`` is False, the folder is in use, or the
        cluster cannot be reached.
    """
    if jobs is None:
        jobs = os.cpu_count() or 1
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    started = time.perf_counter()
    root = Path(out_dir)
    root.mkdir(parents=True, exist_ok=True)
    configs = expand(spec)
    engine = _engine_name(jobs, scheduler)
    with _folder_lock(root):
        store = _store_for(root, spec)
        if store.has_data() and not resume:
            raise SweepError(
                f"{root} holds the results of a sweep; resume it (--resume) or "
                "choose another folder"
            )
        for bad in store.recover():
            print(f"sweep: {bad.with_suffix('')} was unreadable; set aside as {bad.name}, its "
                  "runs are run again", file=stream or sys.stderr)  # fmt: skip
        (root / "spec.toml").write_text(spec.text, encoding="utf-8")
        done = store.done_ids()
        other = store.code_versions() - {code_version()}
        if done and other:
            print(
                f"sweep: warning: {root} holds runs computed by other code "
                f"({', '.join(sorted(other))}; now {code_version()}); the new runs may not "
                "match them bit for bit",
                file=stream or sys.stderr,
            )
        todo = [c for c in configs if c.run_id not in done]
        skipped = len(configs) - len(todo)
        meter = _Progress(len(todo), stream) if progress and todo else None
        results: list[RunResult] = []
        lost: list[RunConfig] = []
        last_flush = time.perf_counter()
        stop = _Interrupt(stream).__enter__()
        if not todo:
            source: Iterator[RunResult] = iter(())
        elif scheduler is not None:
            source = _dask_results(todo, scheduler, spec.traces, lost, stop)
        elif jobs == 1 or len(todo) == 1:
            source = _serial_results(todo, spec.traces, stop)
        else:
            source = _pool_results(todo, min(jobs, len(todo)), spec.traces, stop)
        try:
            for result in source:
                if result.trace is not None:
                    _write_trace(root, result)
                    result.trace = None
                store.add(result)
                results.append(result)
                if meter:
                    meter.update(result)
                if time.perf_counter() - last_flush >= flush_seconds:
                    store.flush()
                    last_flush = time.perf_counter()
                if on_result:
                    on_result(result)
        except KeyboardInterrupt:  # a second Ctrl-C: the runs in progress are abandoned
            stop.requested = True
        finally:
            stop.__exit__()
            with contextlib.suppress(Exception):
                close = getattr(source, "close", None)
                if close:
                    close()
            store.flush()
            if meter:
                meter.close()
        interrupted = stop.requested
        outcome = SweepResult(
            configs, skipped, results, lost, interrupted, time.perf_counter() - started, engine
        )
        if summary:
            outcome.files = write_summary(root, spec, configs)
        _write_session(root, spec, outcome, jobs)
    return outcome


def _write_session(root: Path, spec: SweepSpec, outcome: SweepResult, jobs: int) -> None:
    import platform

    counts = Counter(r.status for r in outcome.results)
    info = {
        "name": spec.name,
        "spec": spec.source,
        "engine": outcome.engine,
        "jobs": jobs,
        "machine": {
            "host": socket.gethostname(),
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
        },
        "runs_in_spec": len(outcome.configs),
        "already_done": outcome.skipped,
        "ran": len(outcome.results),
        "ok": counts["ok"],
        "diverged": counts["diverged"],
        "failed": counts["failed"],
        "lost": len(outcome.lost),
        "interrupted": outcome.interrupted,
        "complete": outcome.complete,
        "wall_time_s": round(outcome.wall_time_s, 3),
        "run_time_s": round(sum(r.wall_time_s for r in outcome.results), 3),
        "files": {k: str(v) for k, v in outcome.files.items()},
    }
    tmp = root / "sweep.json.tmp"
    tmp.write_text(json.dumps(info, indent=2))
    os.replace(tmp, root / "sweep.json")


# ============================================================================================
# summary
# ============================================================================================


def percentile(values: Sequence[float] | np.ndarray, q: float) -> float:
    """The ``q``-th percentile (0-100) with NaN counted as worse than any number (+inf).

    Identical to ``numpy.percentile(values, q)`` (linear interpolation) when the two
    samples it interpolates between are finite; +inf when the interpolation involves +inf
    (numpy would give NaN or inf there). NaN for no values.
    """
    v = np.asarray(values, dtype=float).ravel().copy()
    if v.size == 0:
        return math.nan
    v[np.isnan(v)] = math.inf
    v.sort()
    pos = q / 100.0 * (v.size - 1)
    lo = int(math.floor(pos))
    frac = pos - lo
    if frac == 0.0:
        return float(v[lo])
    if math.isinf(v[min(lo + 1, v.size - 1)]):
        return math.inf
    return float(np.percentile(v, q))


def _group_key(row: Mapping[str, Any], columns: Sequence[str]) -> tuple[Any, ...]:
    key = []
    for c in columns:
        v = row.get(c)
        key.append(None if v is None or (isinstance(v, float) and math.isnan(v)) else v)
    return tuple(key)


def _sort_key(key: tuple[Any, ...]) -> tuple[Any, ...]:
    return tuple((0, "") if v is None else (1, v) if _is_number(v) else (2, str(v)) for v in key)


def summarize_sweep(rows: Sequence[Mapping[str, Any]], by: Sequence[str]) -> list[dict[str, Any]]:
    """Statistics over the runs of each group, one row per group and metric.

    Parameters
    ----------
    rows : sequence of mappings
        Result rows (one per run and joint), as stored.
    by : sequence of str
        Grouping columns, e.g. ``["controller", "scenario", "payload", "joint"]``.

    Returns
    -------
    list of dict
        The ``by`` columns, ``metric``, ``n`` (runs), ``median``, ``p5``, ``p95``, ``worst``
        (the maximum: larger is worse for every metric), ``n_undefined`` (NaN: never
        settled, threshold never reached) and ``n_diverged``. Undefined values and diverged
        runs count as +inf (see :func:`percentile`).
    """
    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(_group_key(row, by), []).append(row)
    out = []
    for key in sorted(groups, key=_sort_key):
        members = groups[key]
        diverged = np.array([bool(r["diverged"]) for r in members])
        for metric in _METRICS:
            values = np.array([float(r[metric]) for r in members], dtype=float)
            undefined = np.isnan(values) & ~diverged
            values[np.isnan(values) | diverged] = math.inf
            out.append(
                {
                    **dict(zip(by, key, strict=True)),
                    "metric": metric,
                    "n": len(members),
                    "median": percentile(values, 50),
                    "p5": percentile(values, 5),
                    "p95": percentile(values, 95),
                    "worst": float(np.max(values)),
                    "n_undefined": int(undefined.sum()),
                    "n_diverged": int(diverged.sum()),
                }
            )
    return out


def _fmt(value: Any, spec: str = "{:.4g}") -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        if math.isinf(value):
            return "n.s."
        return spec.format(value)
    return str(value)


def _write_csv(path: Path, rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> None:
    import csv

    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for row in rows:
            cells = []
            for c in columns:
                v = row.get(c)
                if v is None:
                    cells.append("")
                elif isinstance(v, float):
                    cells.append("inf" if math.isinf(v) else ("nan" if math.isnan(v) else repr(v)))
                else:
                    cells.append(str(v))
            writer.writerow(cells)
    os.replace(tmp, path)


def _spec_rows(table: Any, configs: Sequence[RunConfig]) -> list[dict[str, Any]]:
    """Result rows of the spec's runs (a store can hold runs of an earlier spec)."""
    if table is None:
        return []
    wanted = {c.run_id for c in configs}
    return [r for r in table.to_pylist() if r["run_id"] in wanted]


def summary_markdown(
    spec: SweepSpec,
    per_condition: list[dict[str, Any]],
    overall: list[dict[str, Any]],
    by: Sequence[str],
    counts: Mapping[str, int],
    failures: Sequence[Mapping[str, Any]] = (),
    notes: Sequence[str] = (),
) -> str:
    """The summary as Markdown: counts, then per metric the overall and per-condition tables."""
    lines = [f"# Sweep {spec.name}: summary", ""]
    if spec.description:
        lines += [spec.description, ""]
    for note in notes:
        lines += [f"> **Note:** {note}", ""]
    swept = (
        ", ".join(
            f"{spec.variable_label(v)} "
            + (
                f"in {list(spec.grid[v])}"
                if v in spec.grid
                else f"~ {spec.random[v][0]}{list(spec.random[v][1])}"
            )
            for v in spec.swept
        )
        or "nothing beyond the seeds"
    )
    fixed = ", ".join(f"{spec.variable_label(k)} = {v}" for k, v in spec.fixed.items())
    lines += [
        f"{counts['total']} runs in the spec: {counts['done']} stored ({counts['diverged']} "
        f"diverged), {counts['failed']} failed, {counts['missing']} not run. Controllers: "
        f"{', '.join(spec.controllers)}; scenarios: {', '.join(spec.scenarios)}; "
        f"{len(spec.seeds)} seeds; {spec.plant} plant, {spec.t_end:g} s per run. Swept: {swept}."
        + (f" Fixed: {fixed}." if fixed else "")
        + (f" Random draws: {spec.samples} (seed {spec.random_seed})." if spec.random else ""),
        "",
        "Statistics over the runs of each cell: median, 5th and 95th percentile (linear "
        "interpolation, numpy's default) and worst case (the maximum; larger is worse for "
        "every metric). A value that is undefined (never settled, threshold never reached) "
        "or comes from a diverged run counts as worse than any number and prints as n.s.; "
        "the last columns count them. Metric definitions: architecture.md section 6.",
        "",
    ]
    cond_cols = [c for c in by if c not in ("controller", "scenario", "joint")]
    for metric in _METRICS:
        fmt = METRIC_COLUMNS[metric][1]
        lines += [f"## {METRIC_LABELS[metric]}", ""]
        for title, rows, cols in (
            ("All conditions pooled", overall, []),
            ("Per condition", per_condition, cond_cols),
        ):
            sel = [r for r in rows if r["metric"] == metric]
            if not sel or (title == "Per condition" and not cond_cols):
                continue
            lines += [f"### {title}", ""]
            head = [
                "controller",
                "scenario",
                *[spec.variable_label(c) for c in cols],
                "joint",
                "n",
                "median",
                "p5",
                "p95",
                "worst",
                "n.s.",
                "diverged",
            ]
            lines.append("| " + " | ".join(head) + " |")
            lines.append("|" + "|".join(["---"] * (3 + len(cols)) + ["---:"] * 7) + "|")
            for r in sel:
                cells = [CONTROLLER_LABELS.get(r["controller"], r["controller"]), r["scenario"]]
                cells += [_fmt(r[c]) for c in cols] + [str(r["joint"]), str(r["n"])]
                cells += [_fmt(r[k], fmt) for k in ("median", "p5", "p95", "worst")]
                cells += [str(r["n_undefined"]), str(r["n_diverged"])]
                lines.append("| " + " | ".join(cells) + " |")
            lines.append("")
    if failures:
        lines += [
            "## Failed runs",
            "",
            "| run id | controller | scenario | seed | error |",
            "|---|---|---|---:|---|",
        ]
        for f in failures:
            error = str(f["error"]).replace("|", "\\|").replace("\n", " ")[:200]
            lines.append(
                f"| {f['run_id']} | {f['controller']} | {f['scenario']} | {f['seed']} | {error} |"
            )
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def write_summary(
    out_dir: str | os.PathLike, spec: SweepSpec, configs: Sequence[RunConfig] | None = None
) -> dict[str, Path]:
    """Write ``summary.csv``, ``summary_overall.csv``, ``summary.md`` and the figures.

    Parameters
    ----------
    out_dir : path-like
        The sweep's folder.
    spec : SweepSpec
        The sweep (its runs are summarised; other runs in the store are ignored).
    configs : sequence of RunConfig, optional
        ``expand(spec)``, if already at hand.

    Returns
    -------
    dict
        Name -> path of every file written.
    """
    root = Path(out_dir)
    configs = expand(spec) if configs is None else configs
    store = _store_for(root, spec)
    rows = _spec_rows(store.read_results(), configs)
    failures_table = store.read_failures()
    done = {r["run_id"] for r in rows}
    latest: dict[str, dict[str, Any]] = {}
    for f in _spec_rows(failures_table, configs):
        if f["run_id"] not in done:
            if f["run_id"] not in latest or f["finished_at"] >= latest[f["run_id"]]["finished_at"]:
                latest[f["run_id"]] = f
    failures = sorted(latest.values(), key=lambda f: f["run_id"])
    by = ["controller", "scenario", *spec.swept, "joint"]
    per_condition = summarize_sweep(rows, by)
    overall = summarize_sweep(rows, ["controller", "scenario", "joint"])
    stat_cols = ["metric", "n", "median", "p5", "p95", "worst", "n_undefined", "n_diverged"]
    files = {
        "summary.csv": root / "summary.csv",
        "summary_overall.csv": root / "summary_overall.csv",
        "summary.md": root / "summary.md",
    }
    _write_csv(files["summary.csv"], per_condition, [*by, *stat_cols])
    _write_csv(
        files["summary_overall.csv"], overall, ["controller", "scenario", "joint", *stat_cols]
    )
    diverged = len({r["run_id"] for r in rows if r["status"] == "diverged"})
    counts = {
        "total": len(configs),
        "done": len(done),
        "diverged": diverged,
        "failed": len(failures),
        "missing": len(configs) - len(done) - len(failures),
    }
    versions = Counter(r["code_version"] for r in rows if r["joint"] == 1)
    notes = []
    if len(versions) > 1:
        listed = ", ".join(f"{v} ({n} runs)" for v, n in versions.most_common())
        notes.append(
            f"the stored runs were computed by {len(versions)} different code versions "
            f"({listed}); results of different code can differ. Run the sweep into a new "
            "folder for results of one version."
        )
    text = summary_markdown(spec, per_condition, overall, by, counts, failures, notes)
    files["summary.md"].write_text(text, encoding="utf-8")
    if rows:
        files.update(sweep_figures(rows, spec, root / "figures"))
    return files


# ---- figures -------------------------------------------------------------------------------


def _controller_color(name: str, index: int) -> str:
    from .analysis.figures import CONTROLLER_STYLES

    extra = ("tab:pink", "tab:olive", "tab:cyan", "tab:gray")
    return str(CONTROLLER_STYLES.get(name, {}).get("color", extra[index % len(extra)]))


def sweep_figures(
    rows: Sequence[Mapping[str, Any]], spec: SweepSpec, folder: str | os.PathLike
) -> dict[str, Path]:
    """Distribution of each metric per controller, and each metric against each swept variable.

    Files (one row of panels per scenario, one column per joint of ``spec.joints``), for
    every metric of ``spec.figure_metrics``:

    - ``distribution_<metric>.png``: box plots (quartiles, whiskers at 1.5 IQR) over every
      run of each controller, all conditions pooled; finite values only, the count of
      undefined or diverged runs is printed above each box;
    - ``<metric>_vs_<variable>.png``: every run as a dot and, for a grid variable, the
      median per value as a line, per controller (a controller's setting: that controller
      only); log x axis for a log-uniform variable or values spanning over 100x.

    Returns
    -------
    dict
        File name -> path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cells: dict[tuple[str, str, int], list[Mapping[str, Any]]] = {}
    for r in rows:
        cells.setdefault((r["scenario"], r["controller"], int(r["joint"])), []).append(r)
    scenarios = [s for s in spec.scenarios if any(k[0] == s for k in cells)]
    controllers = [c for c in spec.controllers if any(k[1] == c for k in cells)]
    joints = list(spec.joints)
    n_runs = len({r["run_id"] for r in rows})
    files: dict[str, Path] = {}

    def metric_values(sel: Sequence[Mapping[str, Any]], metric: str) -> np.ndarray:
        return np.array([np.nan if r["diverged"] else float(r[metric]) for r in sel], dtype=float)

    def panels(title: str) -> tuple[Any, np.ndarray]:
        fig, axes = plt.subplots(
            len(scenarios), len(joints), squeeze=False, constrained_layout=True,
            figsize=(3.2 * len(joints) + 1.0, 2.8 * len(scenarios) + 1.0),
        )  # fmt: skip
        fig.suptitle(title)
        return fig, axes

    def save(fig: Any, name: str) -> None:
        fig.savefig(folder / name, dpi=110)
        plt.close(fig)
        files[name] = folder / name

    for metric in spec.figure_metrics:
        label = METRIC_LABELS[metric]
        fig, axes = panels(f"{spec.name}: {label} per controller, all conditions pooled "
                           f"({n_runs} runs of {spec.t_end:g} s)")  # fmt: skip
        positions = np.arange(1, len(controllers) + 1)
        for i, scen in enumerate(scenarios):
            for k, joint in enumerate(joints):
                ax = axes[i, k]
                values = [metric_values(cells.get((scen, c, joint), []), metric)
                          for c in controllers]  # fmt: skip
                finite = [v[np.isfinite(v)] for v in values]
                ax.boxplot([f if f.size else [np.nan] for f in finite], positions=positions,
                           widths=0.6)  # fmt: skip
                for p, v, f in zip(positions, values, finite, strict=True):
                    if v.size > f.size:
                        ax.annotate(f"{v.size - f.size} n.s.", (p, 1.0), ha="center",
                                    xycoords=("data", "axes fraction"), va="bottom",
                                    fontsize=7, color="tab:red")  # fmt: skip
                ax.set_xticks(positions)
                ax.set_xticklabels([CONTROLLER_LABELS.get(c, c) for c in controllers],
                                   rotation=30, ha="right", fontsize=7)  # fmt: skip
                ax.set_title(f"{scen}, joint {joint}", fontsize=9)
                if k == 0:
                    ax.set_ylabel(label, fontsize=8)
                ax.grid(True, axis="y", alpha=0.3)
        save(fig, f"distribution_{metric}.png")

    for var in spec.swept:
        if not spec.is_numeric(var):
            continue
        owner = _owner(var)
        ctrls = [c for c in controllers if owner in (None, c)]
        xs = np.array([float(r[var]) for r in rows if r.get(var) is not None], dtype=float)
        log_x = (var in spec.random and spec.random[var][0] == "loguniform") or bool(
            xs.size and xs.min() > 0 and xs.max() / xs.min() > 100
        )
        for metric in spec.figure_metrics:
            label = METRIC_LABELS[metric]
            fig, axes = panels(f"{spec.name}: {label} against {spec.variable_label(var)}")
            for i, scen in enumerate(scenarios):
                for k, joint in enumerate(joints):
                    ax = axes[i, k]
                    for ci, ctrl in enumerate(ctrls):
                        sel = [r for r in cells.get((scen, ctrl, joint), [])
                               if r.get(var) is not None]  # fmt: skip
                        if not sel:
                            continue
                        x = np.array([float(r[var]) for r in sel])
                        y = metric_values(sel, metric)
                        color = _controller_color(ctrl, ci)
                        ok = np.isfinite(y)
                        ax.plot(x[ok], y[ok], "o", ms=3, alpha=0.5, color=color,
                                label=CONTROLLER_LABELS.get(ctrl, ctrl))  # fmt: skip
                        if var in spec.grid:
                            grid_x = sorted(set(x.tolist()))
                            med = [percentile(y[x == gx], 50) for gx in grid_x]
                            ax.plot(grid_x, [m if math.isfinite(m) else np.nan for m in med],
                                    "-", color=color, lw=1.3)  # fmt: skip
                    if log_x:
                        ax.set_xscale("log")
                    ax.set_title(f"{scen}, joint {joint}", fontsize=9)
                    ax.set_xlabel(spec.variable_label(var), fontsize=8)
                    if k == 0:
                        ax.set_ylabel(label, fontsize=8)
                    ax.grid(True, alpha=0.3)
            handles, labels = axes[0, 0].get_legend_handles_labels()
            if handles:
                what = "dots: runs" + ("; lines: median per grid value" if var in spec.grid else "")
                fig.legend(handles, labels, loc="outside lower center", ncol=len(handles),
                           fontsize=8, title=what, title_fontsize=8)  # fmt: skip
            save(fig, f"{metric}_vs_{re.sub(r'[^A-Za-z0-9_-]+', '_', var)}.png")
    return files
