"""The parser of a sweep spec (TOML): :func:`load_spec`, :func:`loads_spec`, one function
per table, and :class:`SpecError`\\ s that name the file and line and list what is accepted.

Every value is checked here, once, where the spec is read: condition variables against
the plant's parameter table (``payload = 60`` is refused with its line), controller
settings by building the controller. The vocabulary (variables, distributions,
:class:`SweepSpec`) is :mod:`nnpid_cosim.experiments.sweep.variables`, re-exported here.
"""

from __future__ import annotations

import math
import os
import re
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from nnpid_cosim.constants import DURATION, N_JOINTS
from nnpid_cosim.errors import choice_message
from nnpid_cosim.experiments.sweep.spec_variables import (
    _VARIABLE_TABLES,
    _check_across,
    _parse_fixed,
    _parse_grid,
    _parse_random,
)
from nnpid_cosim.experiments.sweep.spec_variables import SpecLocator as _Locator
from nnpid_cosim.experiments.sweep.variables import (
    _METRICS,
    DEFAULT_FIGURE_METRICS,
    DISTRIBUTIONS,
    METRIC_LABELS,
    VARIABLES,
    SpecError,
    SweepError,
    SweepSpec,
    _accepted,
    _is_number,
)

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
    "mode_problem",
]

_TOP_KEYS = ("name", "description", "controllers", "scenarios", "seeds", "run", "fixed", "grid",
             "random", "summary")  # fmt: skip
_RUN_KEYS = ("t_end", "plant", "fmu", "traces", "mode")
_SUMMARY_KEYS = ("metrics", "joints")


# ---- top level ------------------------------------------------------------------------------


def _parse_toml(text: str, source: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"\(at line (\d+), column (\d+)\)", str(exc))
        where = f"{source}:{m.group(1)}" if m else source
        raise SpecError(f"{where}: TOML syntax error: {exc}") from None


def _names(doc: Mapping[str, Any], key: str, registry: Mapping[str, Any], loc: _Locator):
    value = doc.get(key)
    if value is None:
        raise loc.error(f"`{key}` is required: a list of names out of {_accepted(registry)}")
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise loc.error(f"`{key}` must be a non-empty list of names", (), (key,))
    bad = [v for v in value if v not in registry]
    if bad:
        raise loc.error(choice_message(key[:-1], bad[0], registry), (), (key,))
    if len(set(value)) != len(value):
        raise loc.error(f"`{key}` lists a name twice", (), (key,))
    return tuple(value)


def _parse_seeds(doc: Mapping[str, Any], loc: _Locator) -> tuple[int, ...]:
    raw = doc.get("seeds")
    if raw is None:
        raise loc.error("`seeds` is required: a list of integers >= 0 or {first = .., count = ..}")
    if isinstance(raw, Mapping):
        bad = [k for k in raw if k not in ("first", "count")]
        if bad or not {"first", "count"} <= set(raw):
            raise loc.error(
                "seeds as a table needs exactly `first` and `count` (integers)", (), ("seeds",)
            )
        first, count = raw["first"], raw["count"]
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in (first, count)) or (
            first < 0 or count < 1
        ):
            raise loc.error(
                f"seeds needs integers first >= 0 and count >= 1, got first = "
                f"{first!r}, count = {count!r}",
                (),
                ("seeds",),
            )
        from nnpid_cosim.experiments.sweep.expand import MAX_RUNS

        if count > MAX_RUNS:  # refused before a tuple of `count` seeds is made
            limit = f"the limit of {MAX_RUNS:,} runs per campaign"
            message = f"seeds count = {count:,} is over {limit} (every seed is at least one run)"
            raise loc.error(f"{message}; split the campaign", (), ("seeds",))
        return tuple(range(first, first + count))
    if isinstance(raw, list) and raw:
        if not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in raw):
            raise loc.error(f"seeds must be integers >= 0, got {raw!r}", (), ("seeds",))
        if len(set(raw)) != len(raw):
            raise loc.error("seeds lists a seed twice", (), ("seeds",))
        return tuple(raw)
    raise loc.error(
        f"seeds must be a non-empty list of integers or {{first = .., count = ..}}, got {raw!r}",
        (),
        ("seeds",),
    )


def _table(doc: Mapping[str, Any], key: str, loc: _Locator) -> dict[str, Any]:
    value = doc.get(key, {})
    if not isinstance(value, Mapping):
        raise loc.error(f"`{key}` must be a table [{key}]", (), (key,))
    return dict(value)


def _unknown_keys(table: Mapping[str, Any], accepted: Sequence[str], where: str, loc: _Locator):
    bad = [k for k in table if k not in accepted]
    if bad:
        raise loc.error(
            choice_message("key", bad[0], accepted, where=f" in [{where}]"),
            (where,),
            (bad[0],),
        )


# ---- [run] ----------------------------------------------------------------------------------


def _parse_run(
    run: Mapping[str, Any], loc: _Locator, base_dir: str | os.PathLike | None
) -> tuple[float, str, str | None, bool, str]:
    """``(t_end, plant, fmu_path, traces, mode)`` of ``[run]``."""
    from nnpid_cosim.experiments.scenarios import check_plant

    _unknown_keys(run, _RUN_KEYS, "run", loc)
    t_end = run.get("t_end", DURATION)
    if not _is_number(t_end) or not math.isfinite(t_end) or t_end <= 0:
        raise loc.error(f"t_end must be a number > 0 (s), got {t_end!r}", ("run",), ("t_end",))
    plant = run.get("plant", "analytical")
    try:
        check_plant(plant)
    except ValueError as exc:
        raise loc.error(str(exc), ("run",), ("plant",)) from None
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
    mode = run.get("mode", "auto")
    problem = mode_problem(mode, plant)
    if problem:
        raise loc.error(problem, ("run",), ("mode",))
    return float(t_end), plant, fmu_path, traces, mode


def mode_problem(mode: Any, plant: str) -> str | None:
    """Why the runs of a sweep on ``plant`` cannot run in ``mode`` (None: they can)."""
    from nnpid_cosim.errors import check_run_mode
    from nnpid_cosim.experiments.scenarios import check_mode

    try:
        check_run_mode(mode)
    except ValueError as exc:
        return str(exc)
    try:
        check_mode(mode, plant)
    except ValueError as exc:
        return f'mode = "{mode}" cannot run plant = "{plant}": {exc}'
    return None


# ---- [summary] ------------------------------------------------------------------------------


def _parse_summary(summary: Mapping[str, Any], loc: _Locator) -> tuple[tuple[str, ...], tuple]:
    """``(figure metrics, joints)`` of ``[summary]``."""
    _unknown_keys(summary, _SUMMARY_KEYS, "summary", loc)
    metrics = summary.get("metrics", list(DEFAULT_FIGURE_METRICS))
    if not isinstance(metrics, list) or not metrics:
        raise loc.error(
            "metrics must be a non-empty list of metric names", ("summary",), ("metrics",)
        )
    bad = [m for m in metrics if m not in _METRICS]
    if bad:
        raise loc.error(
            choice_message("metric", bad[0], _METRICS),
            ("summary",),
            ("metrics",),
        )
    every_joint = list(range(1, N_JOINTS + 1))
    joints = summary.get("joints", every_joint)
    if (
        not isinstance(joints, list)
        or not joints
        or not all(
            isinstance(j, int) and not isinstance(j, bool) and j in every_joint for j in joints
        )
    ):
        raise loc.error(
            f"joints must be a non-empty list out of {', '.join(map(str, every_joint))}, "
            f"got {joints!r}",
            ("summary",),
            ("joints",),
        )
    return tuple(metrics), tuple(sorted(set(joints)))


# ---- the spec -------------------------------------------------------------------------------


def loads_spec(
    text: str, source: str = "<string>", base_dir: str | os.PathLike | None = None
) -> SweepSpec:
    """Parse a sweep spec from TOML text.

    Parameters
    ----------
    text : str
        The TOML text (format: the docstring of :mod:`nnpid_cosim.experiments.sweep`).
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
        For a TOML syntax error, an unknown key or a bad value (a payload outside the
        plant's range, a setting its controller refuses, ...); the message names the line
        and lists what is accepted.
    """
    from nnpid_cosim.controllers import CONTROLLERS
    from nnpid_cosim.experiments.scenarios import SCENARIOS

    loc = _Locator(text, source)
    doc = _parse_toml(text, source)
    unknown = [k for k in doc if k not in _TOP_KEYS]
    if unknown:
        raise loc.error(choice_message("key", unknown[0], _TOP_KEYS), (), (unknown[0],))
    controllers = _names(doc, "controllers", CONTROLLERS, loc)
    scenarios = _names(doc, "scenarios", SCENARIOS, loc)
    seeds = _parse_seeds(doc, loc)
    for key in ("name", "description"):
        if key in doc and not isinstance(doc[key], str):
            raise loc.error(f"`{key}` must be a string", (), (key,))
    name = doc.get("name") or (Path(source).stem if source != "<string>" else "sweep")
    t_end, plant, fmu_path, traces, mode = _parse_run(_table(doc, "run", loc), loc, base_dir)
    raw = {key: _table(doc, key, loc) for key in _VARIABLE_TABLES}
    fixed = _parse_fixed(raw["fixed"], loc, controllers)
    grid = _parse_grid(raw["grid"], loc, controllers)
    random, samples, random_seed = _parse_random(raw["random"], loc, controllers)
    _check_across({"fixed": fixed, "grid": grid, "random": random}, t_end, loc)
    figure_metrics, joints = _parse_summary(_table(doc, "summary", loc), loc)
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
        mode=mode,
        fixed=fixed,
        grid=grid,
        random=random,
        samples=samples,
        random_seed=random_seed,
        figure_metrics=figure_metrics,
        joints=joints,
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
