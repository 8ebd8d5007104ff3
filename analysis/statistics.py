"""Statistics over seeds: bootstrap intervals of medians, paired signed-rank tests, Holm.

What a comparison of two controllers over the evaluation seeds reports, and how:

Median and its interval
    The median over seeds with a bootstrap 95 % confidence interval by the **percentile
    method**: ``n_resamples`` (default :data:`BOOTSTRAP_RESAMPLES` = 10,000) resamples of
    the n values drawn with replacement, the median of each, and the interval between the
    2.5 % and 97.5 % order statistics of those medians (no interpolation, so infinite
    values stay usable). The resampling is seeded (``seed`` is a parameter; the same inputs
    and seed give the same interval).

Paired comparison
    For a controller X and a baseline Y run on the same seeds, the differences
    :math:`d_s = X_s - Y_s` (metric units) are tested with the **Wilcoxon signed-rank test**,
    two-sided (``scipy.stats.wilcoxon``, zero differences dropped, ``zero_method="wilcox"``);
    all-zero differences give p = 1. ``median_diff`` is the median of the :math:`d_s`, with
    its bootstrap interval (the pairs are resampled together).

A deterministic baseline
    A controller whose runs do not depend on the seed (the fixed-gain PID without sensor
    noise) is compared by its single value b: :math:`d_s = X_s - b`, tested with the
    one-sample signed-rank test of the :math:`d_s` about 0. This is the paired test above with
    :math:`Y_s = b` for every seed.

Holm correction
    Within a family of m tests (by default all rows of one scenario and metric: every joint
    and every baseline), the Holm step-down adjusted p-values
    :math:`\\tilde p_{(i)} = \\max_{j \\le i} \\min\\{1, (m - j + 1)\\,p_{(j)}\\}` for the
    p-values in ascending order :math:`p_{(1)} \\le \\dots \\le p_{(m)}`. Rejecting where
    :math:`\\tilde p < \\alpha` controls the family-wise error rate at :math:`\\alpha`.

Equivalence
    The two one-sided tests (TOST) of :mod:`~nnpid_cosim.analysis.equivalence` with its
    stated margins (0.02 s on the times, 1 % on %OS, 0.05 deg on e_ss, 10 % of the baseline's
    median for IAE and the tracking metrics): ``tost_p`` is the TOST p-value of the paired
    differences, Holm-corrected within the same family as the difference tests for the
    verdict. ``effect_size`` is ``median_diff`` over the baseline's median (NaN where that
    is 0 or not finite).

Verdict
    ``equivalent`` when the Holm-corrected TOST p-value is below 0.05: the median
    difference lies inside the margin (whether or not it is consistently nonzero: a
    difference smaller than the margin is one that does not matter). Otherwise ``better`` or
    ``worse`` when :math:`\\tilde p < 0.05`, by the sign of ``median_diff`` (of the
    signed-rank sum if the median difference is 0) and whether lower is better for the metric
    (:data:`LOWER_IS_BETTER`: it is, for every metric of ``metrics.csv``);
    ``indistinguishable`` otherwise (neither a difference nor an equivalence shown). With
    fewer than 6 seeds no two-sided signed-rank p-value can fall below 0.05, and with fewer
    than 5 no one-sided one, so every verdict is ``indistinguishable``.

Missing values
    As in ``analysis.tables``, a metric that is NaN (a response that never settles) or that
    comes from a diverged run counts as +inf, i.e. worse than any number; two +inf values
    are a tie (difference 0). A cell whose values are NaN for both controllers on every
    seed is a metric that does not apply there (the recovery time without a disturbance) and
    gets no row.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

from .equivalence import effect_size, equivalence_margin, tost_p
from .registry import DIAGNOSTIC_COLUMNS, METRICS_CSV_COLUMNS
from .signed_rank import signed_rank_pvalue
from .tracking import TRACKING_CSV_COLUMNS

__all__ = [
    "BOOTSTRAP_RESAMPLES",
    "ALPHA",
    "LOWER_IS_BETTER",
    "COMPARISON_COLUMNS",
    "VERDICTS",
    "MedianInterval",
    "Comparison",
    "bootstrap_median_ci",
    "holm",
    "signed_rank_p",
    "compare",
    "verdict",
    "comparison_rows",
]

#: Bootstrap resamples per interval.
BOOTSTRAP_RESAMPLES: int = 10_000

#: Significance level of the verdicts (after the Holm correction).
ALPHA: float = 0.05

#: Metric column -> whether a lower value is better. For all of them it is: errors, times,
#: overshoot, effort and its variation (a shorter rise or peak time is a faster response).
LOWER_IS_BETTER: dict[str, bool] = {
    name: True
    for name in METRICS_CSV_COLUMNS + TRACKING_CSV_COLUMNS
    if name not in DIAGNOSTIC_COLUMNS  # reported per run, not compared
}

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

#: The possible verdicts.
VERDICTS: tuple[str, ...] = ("better", "worse", "equivalent", "indistinguishable")


@dataclass(frozen=True)
class MedianInterval:
    """A median and its bootstrap confidence interval (units of the sample).

    Attributes
    ----------
    median, low, high : float
        Sample median and the percentile-bootstrap interval's bounds.
    n : int
        Sample size.
    n_resamples : int
        Bootstrap resamples used.
    confidence : float
        Confidence level (0.95).
    """

    median: float
    low: float
    high: float
    n: int
    n_resamples: int
    confidence: float


@dataclass(frozen=True)
class Comparison:
    """A controller against a baseline over seeds (differences controller - baseline).

    Attributes
    ----------
    median_diff, ci_low, ci_high : float
        Median of the differences and its bootstrap interval (metric units).
    p_value : float
        Two-sided Wilcoxon signed-rank p-value of the differences (uncorrected).
    n : int
        Number of differences (seeds).
    direction : int
        -1, 0 or +1: the sign of ``median_diff``, or of the signed-rank sum when the median
        difference is 0.
    deterministic_baseline : bool
        Whether the baseline was a single value.
    """

    median_diff: float
    ci_low: float
    ci_high: float
    p_value: float
    n: int
    direction: int
    deterministic_baseline: bool


# --------------------------------------------------------------------------------------------
# checks
# --------------------------------------------------------------------------------------------


def _sample(name: str, x: ArrayLike, *, allow_inf: bool = True) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 1-D array of numbers, got {x!r}") from exc
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array, got shape {arr.shape}")
    if np.any(np.isnan(arr)):
        raise ValueError(
            f"{name} contains NaN at index {int(np.flatnonzero(np.isnan(arr))[0])}; count a "
            "missing value as +inf (worse than any number) or drop it before the statistics"
        )
    if not allow_inf and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def _check_resamples(n_resamples: int, confidence: float) -> tuple[int, float]:
    if int(n_resamples) != n_resamples or n_resamples < 100:
        raise ValueError(f"n_resamples must be an integer >= 100, got {n_resamples!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    return int(n_resamples), float(confidence)


# --------------------------------------------------------------------------------------------
# building blocks
# --------------------------------------------------------------------------------------------


def _medians(x: np.ndarray) -> np.ndarray:
    """Row medians of a 2-D array that may hold +-inf (np.median of inf - inf is NaN)."""
    s = np.sort(x, axis=-1)
    n = s.shape[-1]
    if n % 2:
        return s[..., n // 2]
    a, b = s[..., n // 2 - 1], s[..., n // 2]
    with np.errstate(invalid="ignore"):
        mid = 0.5 * (a + b)
    return np.where(a == b, a, mid)


def bootstrap_median_ci(
    x: ArrayLike,
    *,
    n_resamples: int = BOOTSTRAP_RESAMPLES,
    confidence: float = 0.95,
    seed: int | Sequence[int] = 0,
) -> MedianInterval:
    """Median of ``x`` and its percentile-bootstrap confidence interval.

    With :math:`B` resamples :math:`x^{*b}` (n values drawn with replacement) and their
    medians sorted, :math:`m^*_{(1)} \\le \\dots \\le m^*_{(B)}`, the interval is
    :math:`[m^*_{(\\lceil B\\alpha/2 \\rceil)},\\ m^*_{(\\lceil B(1-\\alpha/2) \\rceil)}]`,
    :math:`\\alpha = 1 -` ``confidence``.

    Parameters
    ----------
    x : array_like, shape (n,)
        The sample (any units; +-inf allowed, NaN refused).
    n_resamples : int
        Bootstrap resamples B (>= 100; default 10,000).
    confidence : float
        Confidence level (default 0.95).
    seed : int or sequence of int
        Seed of the resampling (``numpy.random.default_rng``).

    Returns
    -------
    MedianInterval
        The median and the interval, in the units of ``x``.
    """
    arr = _sample("x", x)
    n_resamples, confidence = _check_resamples(n_resamples, confidence)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, arr.size, size=(n_resamples, arr.size))
    medians = np.sort(_medians(arr[idx]))
    alpha = 1.0 - confidence
    lo_k = max(1, math.ceil(n_resamples * alpha / 2.0 - 1e-9))
    hi_k = min(n_resamples, math.ceil(n_resamples * (1.0 - alpha / 2.0) - 1e-9))
    return MedianInterval(
        median=float(_medians(arr[None, :])[0]),
        low=float(medians[lo_k - 1]),
        high=float(medians[hi_k - 1]),
        n=int(arr.size),
        n_resamples=n_resamples,
        confidence=confidence,
    )


def holm(p_values: ArrayLike) -> np.ndarray:
    """Holm step-down adjusted p-values, in the order given.

    .. math::

        \\tilde p_{(i)} = \\max_{j \\le i}\\ \\min\\{1,\\ (m - j + 1)\\, p_{(j)}\\}

    for the p-values sorted ascending (ties keep their order). Rejecting where
    :math:`\\tilde p < \\alpha` controls the family-wise error rate at :math:`\\alpha`.

    Parameters
    ----------
    p_values : array_like, shape (m,)
        Unadjusted p-values in [0, 1].

    Returns
    -------
    numpy.ndarray, shape (m,)
        Adjusted p-values, each >= its unadjusted value and <= the Bonferroni value.
    """
    p = np.asarray(p_values, dtype=float)
    if p.ndim != 1:
        raise ValueError(f"p_values must be a 1-D array, got shape {p.shape}")
    if p.size and not (np.all(np.isfinite(p)) and np.all((p >= 0.0) & (p <= 1.0))):
        raise ValueError(f"p_values must be numbers in [0, 1], got {p.tolist()}")
    m = p.size
    order = np.argsort(p, kind="stable")
    stepped = np.maximum.accumulate((m - np.arange(m)) * p[order])
    out = np.empty(m)
    out[order] = np.minimum(stepped, 1.0)
    return out


def signed_rank_p(differences: ArrayLike) -> float:
    """Two-sided Wilcoxon signed-rank p-value of differences about 0.

    ``scipy.stats.wilcoxon(d, zero_method="wilcox")``: zero differences are dropped; when all
    are zero the p-value is 1 (no evidence of a difference). Infinite differences are ranked
    above every finite one.

    Parameters
    ----------
    differences : array_like, shape (n,)
        Differences (metric units).
    """
    d = _sample("differences", differences)
    if not np.any(d != 0.0):
        return 1.0
    finite_max = np.max(np.abs(d[np.isfinite(d)]), initial=0.0)
    # +-inf: ranked above every finite value (scipy's ranks of inf are the same; a large
    # finite stand-in keeps its normal approximation, when used, free of inf - inf)
    d = np.where(np.isinf(d), np.sign(d) * (2.0 * finite_max + 1.0), d)
    return signed_rank_pvalue(d, "two-sided")


def _direction(d: np.ndarray, median_diff: float) -> int:
    if median_diff > 0.0:
        return 1
    if median_diff < 0.0:
        return -1
    nz = d[d != 0.0]
    if nz.size == 0:
        return 0
    ranks = stats.rankdata(np.abs(nz))  # +-inf ranks above every finite difference
    signed = float(np.sum(np.sign(nz) * ranks))
    return int(np.sign(signed))


def _differences(sample: np.ndarray, baseline: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        d = sample - baseline
    both_inf = np.isinf(sample) & np.isinf(baseline) & (sample == baseline)
    return np.where(both_inf, 0.0, d)


def compare(
    sample: ArrayLike,
    baseline: ArrayLike | float,
    *,
    n_resamples: int = BOOTSTRAP_RESAMPLES,
    confidence: float = 0.95,
    seed: int | Sequence[int] = 0,
) -> Comparison:
    """Compare a controller's values over seeds with a baseline's (paired, or a single value).

    Parameters
    ----------
    sample : array_like, shape (n,)
        The controller's metric on n seeds (metric units; +inf for a missing value).
    baseline : float or array_like, shape (n,)
        The baseline's metric on the same seeds, in the same order (paired); or a single
        value for a deterministic baseline (one-sample test of ``sample - baseline``).
    n_resamples, confidence, seed
        Of the bootstrap interval (:func:`bootstrap_median_ci`).

    Returns
    -------
    Comparison
        Median difference (controller - baseline) with its interval, the signed-rank p-value.
    """
    x = _sample("sample", sample)
    b = np.asarray(baseline, dtype=float)
    deterministic = b.ndim == 0 or b.size == 1
    if deterministic:
        b = _sample("baseline", b.reshape(1))
        y = np.full_like(x, b[0])
    else:
        y = _sample("baseline", b)
        if y.shape != x.shape:
            raise ValueError(
                f"a paired baseline needs one value per seed of the sample ({x.size}), got "
                f"{y.size}; give a single value for a deterministic baseline"
            )
    d = _differences(x, y)
    ci = bootstrap_median_ci(d, n_resamples=n_resamples, confidence=confidence, seed=seed)
    return Comparison(
        median_diff=ci.median,
        ci_low=ci.low,
        ci_high=ci.high,
        p_value=signed_rank_p(d),
        n=int(d.size),
        direction=_direction(d, ci.median),
        deterministic_baseline=deterministic,
    )


def verdict(
    direction: int,
    p_holm: float,
    *,
    lower_is_better: bool,
    alpha: float = ALPHA,
    tost_p_holm: float = 1.0,
) -> str:
    """``equivalent``, ``better``, ``worse`` or ``indistinguishable`` (module docstring).

    Parameters
    ----------
    direction : int
        Sign of the difference controller - baseline (:attr:`Comparison.direction`).
    p_holm : float
        Holm-adjusted p-value of the difference test.
    lower_is_better : bool
        Whether a lower value of the metric is better.
    alpha : float
        Significance level (default 0.05); significant when a p-value is below it.
    tost_p_holm : float
        Holm-adjusted TOST p-value (default 1: no equivalence test).
    """
    if tost_p_holm < alpha:
        return "equivalent"
    if not (p_holm < alpha) or direction == 0:
        return "indistinguishable"
    lower = direction < 0
    return "better" if lower == lower_is_better else "worse"


# --------------------------------------------------------------------------------------------
# comparisons.csv
# --------------------------------------------------------------------------------------------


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
        for key in ("scenario", "controller", "joint", "seed"):
            if key not in row:
                raise ValueError(f"every row needs a {key!r} column; got {sorted(row)}")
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

    out: list[dict[str, object]] = []
    comparisons: list[Comparison] = []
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
                if len(theirs) == 1:
                    y = np.array([_value(next(iter(theirs.values())), metric)])
                else:
                    lost = [s for s in seeds if s not in theirs]
                    if lost:
                        raise ValueError(
                            f"baseline {base!r} has no run for seed(s) {lost} of {controller!r} "
                            f"(scenario {scenario!r}, joint {joint}); a paired comparison "
                            "needs the same seeds"
                        )
                    y = np.array([_value(theirs[s], metric) for s in seeds])
                raw_y = [r.get(metric) for r in theirs.values()]
                if _all_nan(raw_x) and _all_nan(raw_y):
                    continue  # the metric does not apply to this scenario
                key = f"{scenario}|{joint}|{metric}|{base}".encode()
                result = compare(x, y, n_resamples=n_resamples, seed=[seed, zlib.crc32(key)])
                comparisons.append(result)
                base_median = float(_medians(y[None, :])[0])
                margin = equivalence_margin(metric, base_median)
                d = _differences(x, np.broadcast_to(y, x.shape))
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
                        "tost_p": tost_p(d, margin),
                        "effect_size": effect_size(result.median_diff, base_median),
                        "setting": setting,
                        "replicate": replicate,
                    }
                )
    families: dict[tuple[object, ...], list[int]] = {}
    for i, row in enumerate(out):
        families.setdefault(tuple(row[k] for k in family), []).append(i)
    for members in families.values():
        adjusted = holm([out[i]["p_value"] for i in members])
        tost_adjusted = holm([float(out[i]["tost_p"]) for i in members])  # type: ignore[arg-type]
        for i, p_adj, t_adj in zip(members, adjusted, tost_adjusted, strict=True):
            out[i]["p_holm"] = float(p_adj)
            out[i]["verdict"] = verdict(
                comparisons[i].direction,
                float(p_adj),
                lower_is_better=LOWER_IS_BETTER[str(out[i]["metric"])],
                alpha=alpha,
                tost_p_holm=float(t_adj),
            )
    out = [{k: row[k] for k in COMPARISON_COLUMNS} for row in out]
    return out


def _all_nan(values: Sequence[object]) -> bool:
    def missing(v: object) -> bool:
        if v is None or v == "":
            return True
        try:
            return math.isnan(float(v))  # type: ignore[arg-type]
        except (TypeError, ValueError):
            return False

    return all(missing(v) for v in values)
