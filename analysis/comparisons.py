"""The rows of ``comparisons.csv``: a controller against each baseline over seeds, per
scenario, joint and metric, with Holm-corrected verdicts.

The method is :mod:`~nnpid_cosim.analysis.statistics`' (which re-exports
:func:`comparison_rows` and :data:`COMPARISON_COLUMNS`); the building blocks are
:mod:`~nnpid_cosim.analysis.paired`'s and :mod:`~nnpid_cosim.analysis.equivalence`'s.

A report computes the rows of several tuned settings and replicates from tables that share
many cells (the controllers a pair takes from the main campaign), so each row's numbers
are kept in a bounded cache keyed by everything they are computed from: the two samples'
float64 bytes, the metric, the row's key (scenario, joint, metric, baseline), the seed and
the number of resamples. A row found there is the same numbers the computation gives.
"""

from __future__ import annotations

import math
import zlib
from collections import OrderedDict
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from .equivalence import effect_size, equivalence_margin, tost_p
from .paired import (
    ALPHA,
    BOOTSTRAP_RESAMPLES,
    LOWER_IS_BETTER,
    Comparison,
    _differences,
    _medians,
    compare,
    holm,
    verdict,
)

__all__ = [
    "COMPARISON_COLUMNS",
    "ROW_CACHE_SIZE",
    "comparison_rows",
    "scenario_calls",
    "clear_row_cache",
]

#: Columns of ``comparisons.csv``, in order.
COMPARISON_COLUMNS: tuple[str, ...] = (
    "scenario",
    "joint",
    "metric",
    "controller",
    "baseline",
    "median_diff",
    "ci_low",
    "ci_high",
    "p_value",
    "p_holm",
    "verdict",
    "tost_p",
    "effect_size",
    "setting",
    "replicate",
)


#: Rows kept in the cache of computed rows (module docstring).
ROW_CACHE_SIZE: int = 1 << 16

_Numbers = tuple[Comparison, float, float]
_row_cache: OrderedDict[tuple[object, ...], _Numbers] = OrderedDict()


def _value(row: Mapping[str, object], metric: str) -> float:
    if metric not in row:
        raise ValueError(f"a row has no column {metric!r}; it has {sorted(row)}")
    diverged = row.get("diverged", False)
    if isinstance(diverged, str):
        diverged = diverged.strip().lower() in ("true", "1", "yes")
    raw = row[metric]
    value = math.nan if raw is None or raw == "" else float(raw)  # type: ignore[arg-type]
    return math.inf if (diverged or math.isnan(value)) else value


def _cells(
    records: Iterable[Mapping[str, object]], plant: str | None
) -> dict[tuple[str, int, str], dict[int, Mapping[str, object]]]:
    """(scenario, joint, controller) -> seed -> row."""
    cells: dict[tuple[str, int, str], dict[int, Mapping[str, object]]] = {}
    for row in records:
        for column in ("scenario", "controller", "joint", "seed"):
            if column not in row:
                raise ValueError(f"every row needs a {column!r} column; got {sorted(row)}")
        if plant is not None and row.get("plant") != plant:
            continue
        key = (str(row["scenario"]), int(row["joint"]), str(row["controller"]))  # type: ignore[call-overload]
        seed = int(row["seed"])  # type: ignore[call-overload]
        seeds = cells.setdefault(key, {})
        if seed in seeds:
            raise ValueError(
                f"two rows for scenario {key[0]!r}, joint {key[1]}, controller {key[2]!r}, "
                f"seed {seed}; select one plant (plant=...)"
            )
        seeds[seed] = row
    return cells


def comparison_rows(
    records: Iterable[Mapping[str, object]],
    *,
    controller: str = "nnpid-ac",
    baselines: Sequence[str] | None = None,
    metrics: Sequence[str] | None = None,
    plant: str | None = None,
    family: Sequence[str] = ("scenario", "metric"),
    alpha: float = ALPHA,
    n_resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = 0,
    setting: str = "",
    replicate: int | str = "",
) -> list[dict[str, object]]:
    """The rows of ``comparisons.csv`` (:data:`COMPARISON_COLUMNS`) from a metrics table.

    Parameters
    ----------
    records : iterable of mappings
        Rows of ``metrics.csv`` (``analysis.tables.load_metrics``): ``scenario``,
        ``controller``, ``joint``, ``seed``, optional ``plant`` and ``diverged``, and the
        metric columns (their units as in ``metrics.csv``).
    controller : str
        The controller under test (default ``"nnpid-ac"``).
    baselines : sequence of str, optional
        The controllers it is compared with (default every other controller in ``records``).
        A baseline with one seed in a cell is deterministic and compared by that value; one
        with several is paired by seed and must have every seed of ``controller``.
    metrics : sequence of str, optional
        Metric columns (default those of :data:`LOWER_IS_BETTER` present in the rows).
    plant : str, optional
        Use only rows of this plant (``"analytical"`` or ``"fmu"``).
    family : sequence of str
        Columns whose equal values make one Holm family (default scenario and metric: every
        joint and baseline of one claim).
    alpha : float
        Significance level of the verdicts (default 0.05).
    n_resamples : int
        Bootstrap resamples per interval.
    seed : int
        Seed of the bootstrap; each row's resampling is seeded by ``seed`` and its
        scenario, joint, metric and baseline, so a row does not depend on the others.
    setting, replicate : str and int
        Written into the ``setting`` and ``replicate`` columns: the tuned setting
        (``"paper"`` or ``"projected"``) and tuning replicate the rows come from. Select
        the records of one setting and replicate before the call: its rows make their own
        Holm families.

    Returns
    -------
    list of dict
        One row per scenario, joint, metric and baseline: scenarios and joints sorted,
        metrics and baselines in the order given.
    """
    rows_in = list(records)
    cells, baselines, metrics = _checked(rows_in, controller, baselines, metrics, plant, family)
    out: list[dict[str, object]] = []
    directions: list[int] = []
    for scenario, joint in sorted({(s, j) for (s, j, c) in cells if c == controller}):
        mine = cells[(scenario, joint, controller)]
        seeds = sorted(mine)
        for metric in metrics:
            x = np.array([_value(mine[s], metric) for s in seeds])
            raw_x = [mine[s].get(metric) for s in seeds]
            for base in baselines:
                theirs = cells.get((scenario, joint, base))
                if not theirs:
                    continue
                y = _baseline_values(theirs, seeds, metric, base, controller, scenario, joint)
                if _all_nan(raw_x) and _all_nan([r.get(metric) for r in theirs.values()]):
                    continue  # the metric does not apply to this scenario
                key = f"{scenario}|{joint}|{metric}|{base}"
                result, tost, effect = _numbers(x, y, metric, key, seed, n_resamples)
                directions.append(result.direction)
                out.append(
                    {
                        "scenario": scenario,
                        "joint": joint,
                        "metric": metric,
                        "controller": controller,
                        "baseline": base,
                        "median_diff": result.median_diff,
                        "ci_low": result.ci_low,
                        "ci_high": result.ci_high,
                        "p_value": result.p_value,
                        "tost_p": tost,
                        "effect_size": effect,
                        "setting": setting,
                        "replicate": replicate,
                    }
                )
    _holm_verdicts(out, directions, family, alpha)
    return [{k: row[k] for k in COMPARISON_COLUMNS} for row in out]


def scenario_calls(
    records: Iterable[Mapping[str, object]], **options: object
) -> list[tuple[str, list[Mapping[str, object]], dict[str, object]]]:
    """``comparison_rows(records, **options)`` cut into one call per scenario.

    Each call gets the scenario's records and the baselines and metrics that the whole call
    chooses (those of the scenario's records among them), so that, when the Holm families
    lie within a scenario (``family`` holds ``"scenario"``, the default), the calls' rows,
    in the order of the scenarios returned, are the whole call's rows. The arguments are
    checked as by the whole call.

    Returns
    -------
    list of (scenario, records, options)
        One per scenario of the controller under test, scenarios sorted.
    """
    family = options.get("family", ("scenario", "metric"))
    if "scenario" not in family:  # type: ignore[operator]
        raise ValueError(f"a call whose Holm families span scenarios cannot be cut: {family}")
    rows_in = list(records)
    controller = str(options.get("controller", "nnpid-ac"))
    cells, baselines, metrics = _checked(
        rows_in, controller, options.get("baselines"), options.get("metrics"),  # type: ignore[arg-type]
        options.get("plant"), family,  # type: ignore[arg-type]
    )  # fmt: skip
    by_scenario: dict[str, list[Mapping[str, object]]] = {}
    for row in rows_in:
        by_scenario.setdefault(str(row["scenario"]), []).append(row)
    calls = []
    for scenario in sorted({s for (s, _, c) in cells if c == controller}):
        present = {c for (s, _, c) in cells if s == scenario}
        mine = {**options, "metrics": metrics,
                "baselines": [b for b in baselines if b in present]}  # fmt: skip
        calls.append((scenario, by_scenario[scenario], mine))
    return calls


def _checked(
    rows_in: list[Mapping[str, object]],
    controller: str,
    baselines: Sequence[str] | None,
    metrics: Sequence[str] | None,
    plant: str | None,
    family: Sequence[str],
) -> tuple[dict[tuple[str, int, str], dict[int, Mapping[str, object]]], list[str], list[str]]:
    """The cells, baselines and metrics of :func:`comparison_rows`, its arguments checked."""
    unknown_family = [k for k in family if k not in COMPARISON_COLUMNS[:5]]
    if unknown_family:
        raise ValueError(
            f"family columns must be among {list(COMPARISON_COLUMNS[:5])}, got {unknown_family}"
        )
    cells = _cells(rows_in, plant)
    controllers = sorted({c for (_, _, c) in cells})
    if controller not in controllers:
        raise ValueError(f"no rows for controller {controller!r}; have {controllers}")
    if baselines is None:
        baselines = [c for c in controllers if c != controller]
    missing = [b for b in baselines if b not in controllers]
    if missing:
        raise ValueError(f"no rows for baseline(s) {missing}; have {controllers}")
    if metrics is None:
        present = set().union(*(set(r) for r in rows_in)) if rows_in else set()
        metrics = [m for m in LOWER_IS_BETTER if m in present]
    unknown = [m for m in metrics if m not in LOWER_IS_BETTER]
    if unknown:
        raise ValueError(f"unknown metric(s) {unknown}; known: {list(LOWER_IS_BETTER)}")
    return cells, list(baselines), list(metrics)


def _baseline_values(
    theirs: Mapping[int, Mapping[str, object]],
    seeds: Sequence[int],
    metric: str,
    base: str,
    controller: str,
    scenario: str,
    joint: int,
) -> np.ndarray:
    """The baseline's values: its single value (deterministic), or one per seed (paired)."""
    if len(theirs) == 1:
        return np.array([_value(next(iter(theirs.values())), metric)])
    lost = [s for s in seeds if s not in theirs]
    if lost:
        raise ValueError(
            f"baseline {base!r} has no run for seed(s) {lost} of {controller!r} "
            f"(scenario {scenario!r}, joint {joint}); a paired comparison "
            "needs the same seeds"
        )
    return np.array([_value(theirs[s], metric) for s in seeds])


def _numbers(
    x: np.ndarray, y: np.ndarray, metric: str, key: str, seed: int, n_resamples: int
) -> _Numbers:
    """(comparison, TOST p-value, effect size) of one row, from the cache when computed."""
    cache_key = (x.tobytes(), y.tobytes(), metric, key, seed, n_resamples)
    found = _row_cache.get(cache_key)
    if found is not None:
        _row_cache.move_to_end(cache_key)
        return found
    result = compare(x, y, n_resamples=n_resamples, seed=[seed, zlib.crc32(key.encode())])
    base_median = float(_medians(y[None, :])[0])
    margin = equivalence_margin(metric, base_median)
    d = _differences(x, np.broadcast_to(y, x.shape))
    numbers = (result, tost_p(d, margin), effect_size(result.median_diff, base_median))
    _row_cache[cache_key] = numbers
    if len(_row_cache) > ROW_CACHE_SIZE:
        _row_cache.popitem(last=False)
    return numbers


def clear_row_cache() -> None:
    """Forget every computed row (the next call computes each row again)."""
    _row_cache.clear()


def _holm_verdicts(
    out: list[dict[str, object]], directions: Sequence[int], family: Sequence[str], alpha: float
) -> None:
    """Fill in ``p_holm`` and ``verdict``: Holm within each family of rows."""
    families: dict[tuple[object, ...], list[int]] = {}
    for i, row in enumerate(out):
        families.setdefault(tuple(row[k] for k in family), []).append(i)
    for members in families.values():
        adjusted = holm([float(out[i]["p_value"]) for i in members])  # type: ignore[arg-type]
        tost_adjusted = holm([float(out[i]["tost_p"]) for i in members])  # type: ignore[arg-type]
        for i, p_adj, t_adj in zip(members, adjusted, tost_adjusted, strict=True):
            out[i]["p_holm"] = float(p_adj)
            out[i]["verdict"] = verdict(
                directions[i],
                float(p_adj),
                lower_is_better=LOWER_IS_BETTER[str(out[i]["metric"])],
                alpha=alpha,
                tost_p_holm=float(t_adj),
            )


def _all_nan(values: Sequence[object]) -> bool:
    def missing(v: object) -> bool:
        if v is None or v == "":
            return True
        try:
            return math.isnan(float(v))  # type: ignore[arg-type]
        except (TypeError, ValueError):
            return False

    return all(missing(v) for v in values)
