"""Statistics over the runs of a sweep: :func:`percentile` (undefined values worse than any
number) and :func:`summarize_sweep` (median, p5, p95, worst per group and metric).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from nnpid_cosim.experiments.sweep.variables import _METRICS, _is_number

__all__ = [
    "percentile",
    "summarize_sweep",
]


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
