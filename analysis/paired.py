"""Medians over seeds with bootstrap intervals, the paired signed-rank test, Holm, verdicts.

The building blocks of the comparisons over seeds; the method (what is computed, and why)
is described in :mod:`~nnpid_cosim.analysis.statistics`, which re-exports every name here.
The rows of ``comparisons.csv`` are :mod:`~nnpid_cosim.analysis.comparisons`'.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .registry import DIAGNOSTIC_COLUMNS, METRICS_CSV_COLUMNS
from .resampling import resample_counts, resample_medians
from .signed_rank import signed_rank_pvalue
from .tracking import TRACKING_CSV_COLUMNS

__all__ = [
    "BOOTSTRAP_RESAMPLES",
    "ALPHA",
    "LOWER_IS_BETTER",
    "VERDICTS",
    "MedianInterval",
    "Comparison",
    "bootstrap_median_ci",
    "holm",
    "signed_rank_p",
    "compare",
    "verdict",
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


def _quiet(x: float) -> float:
    return math.nan if math.isnan(x) else x


def _mixed_zeros(arr: np.ndarray) -> bool:
    """Whether ``arr`` holds both 0.0 and -0.0 (equal, but not the same float)."""
    signs = np.signbit(arr[arr == 0.0])
    return bool(signs.any() and not signs.all())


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
    alpha = 1.0 - confidence
    lo_k = max(1, math.ceil(n_resamples * alpha / 2.0 - 1e-9))
    hi_k = min(n_resamples, math.ceil(n_resamples * (1.0 - alpha / 2.0) - 1e-9))
    bits = arr.view(np.int64)
    if np.all(bits == bits[0]):  # one value (every resample's median is that value)
        low = high = float(arr[0])
    else:
        if _mixed_zeros(arr):  # which zero a sort puts first: the row sorts decide, as before
            idx = np.random.default_rng(seed).integers(0, arr.size, size=(n_resamples, arr.size))
            low, high = (float(m) for m in np.sort(_medians(arr[idx]))[[lo_k - 1, hi_k - 1]])
        else:
            counts = resample_counts(seed, arr.size, n_resamples)
            medians = np.partition(resample_medians(arr, counts), [lo_k - 1, hi_k - 1])
            # NaN (the midpoint of -inf and inf) as numpy's sort writes it: the quiet NaN
            low, high = (_quiet(float(medians[k - 1])) for k in (lo_k, hi_k))
    return MedianInterval(
        median=float(_medians(arr[None, :])[0]),
        low=low,
        high=high,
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

    ``scipy.stats.wilcoxon(d, zero_method="wilcox")``, the same float, cached by what it
    depends on (:func:`~nnpid_cosim.analysis.signed_rank.signed_rank_pvalue`): zero
    differences are dropped; when all are zero the p-value is 1 (no evidence of a
    difference). Infinite differences are ranked above every finite one.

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
    from scipy import stats  # on first use: importing scipy.stats costs about a second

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
