"""The variable tables of a sweep spec: ``[fixed]``, ``[grid]`` and ``[random]``.

Each table's values are flattened to ``"variable"`` or ``"controller.setting"`` keys,
checked where they are read (a condition against the plant's parameter table, a
distribution's parameters, a grid's list) and checked across the tables (one variable in
one table, the run's length against time-valued settings). Errors are
:class:`~nnpid_cosim.experiments.sweep.variables.SpecError`\\ s with the file and line
(:class:`SpecLocator`). Private to :mod:`nnpid_cosim.experiments.sweep.spec`, which
parses the rest of the spec.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from nnpid_cosim.errors import accepted_text, choice_message
from nnpid_cosim.experiments.sweep.variables import (
    _RESERVED_SETTINGS,
    DISTRIBUTIONS,
    VARIABLES,
    SpecError,
    _accepted,
    _freeze,
    _is_number,
    _jsonable,
    _owner,
    _setting_names,
    check_condition,
)
from nnpid_cosim.files.tomlfile import TomlLocator

__all__ = ["SpecLocator"]

#: the tables of variables, in the order a variable's values are looked up
_VARIABLE_TABLES = ("fixed", "grid", "random")


class SpecLocator(TomlLocator):
    """The spec's locator: errors are :class:`SpecError`\\ s with ``file:line``."""

    def error(self, message: str, table: Sequence[str] = (), keys: Sequence[str] = ()) -> SpecError:
        return SpecError(f"{self.where(self.line(table, keys))}: {message}")


def _is_distribution(value: Any) -> bool:
    return isinstance(value, Mapping) and len(value) == 1 and next(iter(value)) in DISTRIBUTIONS


def _condition(variable: str, value: Any, fail: Callable[[str], SpecError]) -> float:
    try:
        return check_condition(variable, value)
    except ValueError as exc:
        raise fail(str(exc)) from None


# ---- [fixed], [grid], [random] --------------------------------------------------------------


def _flatten(
    table: Mapping[str, Any],
    where: str,
    loc: SpecLocator,
    controllers: Sequence[str],
    leaf: Callable,
) -> dict[str, Any]:
    """``{payload: v, nnpid-ac: {q: v}}`` -> ``{payload: v, "nnpid-ac.q": v}``, checked."""
    from nnpid_cosim.controllers import CONTROLLERS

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
                        choice_message("setting", name, accepted, where=f" of controller {key!r}"),
                        (where,),
                        (key, name),
                    )
                out[f"{key}.{name}"] = leaf(f"{key}.{name}", sub, (key, name))
            continue
        raise loc.error(
            choice_message("variable", key, VARIABLES, where=f" in [{where}]") + ", and the "
            f"settings of a listed controller as <controller>.<setting> "
            f"({_accepted(controllers)})",
            (where,),
            (key,),
        )
    return out


def _parse_fixed(table: Mapping[str, Any], loc: SpecLocator, controllers: Sequence[str]):
    def leaf(var: str, value: Any, keys: tuple[str, ...]) -> Any:
        if var in VARIABLES:
            return _condition(var, value, lambda m: loc.error(m, ("fixed",), keys))
        return _freeze(value)

    return _flatten(table, "fixed", loc, controllers, leaf)


def _parse_grid(table: Mapping[str, Any], loc: SpecLocator, controllers: Sequence[str]):
    def leaf(var: str, value: Any, keys: tuple[str, ...]) -> tuple[Any, ...]:
        if not isinstance(value, list) or not value:
            raise loc.error(
                f"a grid variable takes a non-empty list of values, got {value!r} for "
                f"{var} (one value for every run goes in [fixed])",
                ("grid",),
                keys,
            )
        if var in VARIABLES:
            values = [_condition(var, v, lambda m: loc.error(m, ("grid",), keys)) for v in value]
        else:
            values = list(value)
        if len({json.dumps(_jsonable(v), sort_keys=True) for v in values}) != len(values):
            raise loc.error(f"grid variable {var} lists a value twice", ("grid",), keys)
        return tuple(_freeze(v) for v in values)

    return _flatten(table, "grid", loc, controllers, leaf)


def _parse_random(table: Mapping[str, Any], loc: SpecLocator, controllers: Sequence[str]):
    """``(random variables, samples, seed)`` of ``[random]``."""
    table = dict(table)
    samples = table.pop("samples", None)
    random_seed = table.pop("seed", 0)

    def leaf(var: str, value: Any, keys: tuple[str, ...]) -> tuple[str, tuple[Any, ...]]:
        def fail(m: str) -> SpecError:
            return loc.error(m, ("random",), keys)

        if not _is_distribution(value):
            raise fail(
                f"a random variable takes one distribution, e.g. {var} = "
                "{ uniform = [low, high] }; "
                + accepted_text((f"{k} = {v}" for k, v in DISTRIBUTIONS.items()), sep="; ")
            )
        dist, params = next(iter(value.items()))
        if not isinstance(params, list) or not params:
            raise fail(f"{dist} takes a list: {DISTRIBUTIONS[dist]}")
        if dist == "choice":
            if var in VARIABLES:
                params = [_condition(var, v, fail) for v in params]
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
                _condition(var, v, fail)
        return dist, (low, high)

    random = _flatten(table, "random", loc, controllers, leaf)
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
    return random, samples, random_seed


def _values(table_name: str, value: Any) -> Sequence[Any]:
    """Every value a variable can take in its table."""
    if table_name == "fixed":
        return (value,)
    if table_name == "grid":
        return value
    return value[1]  # random: (distribution, parameters)


def _check_across(tables: Mapping[str, Mapping[str, Any]], t_end: float, loc: SpecLocator) -> None:
    """What needs more than one table: a variable in one table only, a disturbance inside
    the run, every controller setting accepted by its controller."""
    from nnpid_cosim.controllers import make_controller

    names = list(_VARIABLE_TABLES)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            both = [v for v in tables[a] if v in tables[b]]
            if both:
                raise loc.error(
                    f"{both[0]} is in both [{a}] and [{b}]; give it in one of them",
                    (b,),
                    tuple(both[0].split(".", 1)),
                )
    for table_name, table in tables.items():
        if "disturbance_start" in table:
            late = [s for s in _values(table_name, table["disturbance_start"]) if s >= t_end]
            if late:
                raise loc.error(
                    f"disturbance_start {late[0]} s is not before t_end {t_end} s "
                    "(the pulse would never act)",
                    (table_name,),
                    ("disturbance_start",),
                )
    fixed = tables["fixed"]
    for table_name, table in tables.items():
        for var, value in table.items():
            ctrl = _owner(var)
            if ctrl is None:
                continue
            setting = var.split(".", 1)[1]
            base = {k.split(".", 1)[1]: v for k, v in fixed.items() if _owner(k) == ctrl}
            for candidate in _values(table_name, value):
                try:
                    make_controller(ctrl, seed=0, **{**base, setting: candidate})
                except Exception as exc:  # noqa: BLE001 - reported with the line
                    raise loc.error(
                        f"{var} = {candidate!r} is not accepted by {ctrl}: {exc}",
                        (table_name,),
                        (ctrl, setting),
                    ) from None
