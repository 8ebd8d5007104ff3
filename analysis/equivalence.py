"""Equivalence tests (TOST) with stated margins, and the effect size of a paired comparison.

A signed-rank test that finds no difference does not show that two controllers are equal;
and a significant difference can be far smaller than any that matters (24 ms on a 0.5 s peak
time). The two one-sided tests (TOST) ask the question the other way round: is the median
paired difference inside a stated margin :math:`\\pm m`?

Margins (:data:`ABSOLUTE_MARGINS`, :data:`RELATIVE_MARGIN`)
    ======================================  ===========================================
    metric                                  margin m
    ======================================  ===========================================
    ``peak_time_s``, ``settling_time_s``,   0.02 s
    ``rise_time_s``, ``recovery_time_s``
    ``overshoot_pct``                       1 % (percentage points of the step)
    ``e_ss_deg``                            0.05 deg
    ``saturated_frac``                      0.01 (1 % of the run)
    every other metric (IAE, the tracking   10 % of the baseline's median value
    and effort metrics, the IAE per move)
    ======================================  ===========================================

    A relative margin needs a finite, nonzero baseline median; where it has none (the
    baseline never settles, or its value is 0) no margin is defined and equivalence is not
    shown (p = 1).

The test (:func:`tost_p`)
    With the paired differences :math:`d_s = X_s - Y_s` (controller - baseline), two
    one-sided Wilcoxon signed-rank tests (``scipy.stats.wilcoxon``, ``zero_method="wilcox"``):
    :math:`H_{01}: \\mathrm{med}(d) \\le -m` against :math:`d > -m` on :math:`d_s + m`
    (``alternative="greater"``), and :math:`H_{02}: \\mathrm{med}(d) \\ge m` against
    :math:`d < m` on :math:`d_s - m` (``alternative="less"``). The TOST p-value is
    :math:`p = \\max(p_1, p_2)`; :math:`p < \\alpha` rejects both, i.e. the difference lies
    inside the margin at level :math:`\\alpha`. A difference of +-inf (a run that never
    settles against one that does) lies outside every margin; two +-inf values are a tie
    (difference 0), as in :mod:`~nnpid_cosim.analysis.statistics`.

Effect size (:func:`effect_size`)
    The median paired difference over the baseline's median, :math:`\\tilde d / \\tilde Y`
    (dimensionless; -0.1 = 10 % lower than the baseline), NaN where the baseline's median is
    0 or not finite, or the median difference is not finite.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .signed_rank import signed_rank_pvalue

__all__ = [
    "ABSOLUTE_MARGINS",
    "RELATIVE_MARGIN",
    "equivalence_margin",
    "tost_p",
    "effect_size",
]

#: metric column -> absolute equivalence margin, in the metric's unit.
ABSOLUTE_MARGINS: dict[str, float] = {
    "peak_time_s": 0.02,
    "settling_time_s": 0.02,
    "rise_time_s": 0.02,
    "recovery_time_s": 0.02,
    "overshoot_pct": 1.0,
    "e_ss_deg": 0.05,
    "saturated_frac": 0.01,
}

#: Margin of every other metric, as a fraction of the baseline's median value.
RELATIVE_MARGIN: float = 0.10


def equivalence_margin(metric: str, baseline_median: float) -> float:
    """The margin m of ``metric`` (in its unit), or NaN where none is defined.

    Parameters
    ----------
    metric : str
        A ``metrics.csv`` column.
    baseline_median : float
        The baseline's median over the seeds (its single value when seed-independent), in
        the metric's unit; used by the relative margins only.
    """
    if metric in ABSOLUTE_MARGINS:
        return ABSOLUTE_MARGINS[metric]
    if not math.isfinite(baseline_median) or baseline_median == 0.0:
        return math.nan
    return RELATIVE_MARGIN * abs(baseline_median)


def _finite_stand_in(d: np.ndarray) -> np.ndarray:
    """+-inf replaced by a finite value ranked above every finite one (see statistics)."""
    finite_max = np.max(np.abs(d[np.isfinite(d)]), initial=0.0)
    return np.where(np.isinf(d), np.sign(d) * (2.0 * finite_max + 1.0), d)


def _one_sided(d: np.ndarray, alternative: str) -> float:
    if not np.any(d != 0.0):
        return 1.0  # every difference on the margin: no evidence either way
    return signed_rank_pvalue(d, alternative)


def tost_p(differences: ArrayLike, margin: float) -> float:
    """TOST p-value that the median of ``differences`` lies inside ``(-margin, margin)``.

    Parameters
    ----------
    differences : array_like, shape (n,)
        Paired differences controller - baseline (metric units; +-inf allowed, NaN refused).
    margin : float
        The equivalence margin m > 0 (metric units); NaN (no margin defined) gives 1.

    Returns
    -------
    float
        :math:`\\max(p_1, p_2)` of the two one-sided signed-rank tests (module docstring).
    """
    d = np.asarray(differences, dtype=float)
    if d.ndim != 1 or d.size == 0:
        raise ValueError(f"differences must be a non-empty 1-D array, got shape {d.shape}")
    if np.any(np.isnan(d)):
        raise ValueError(
            "differences contain NaN; count a missing value as +inf (worse than any number)"
        )
    if math.isnan(margin):
        return 1.0
    if not margin > 0.0 or math.isinf(margin):
        raise ValueError(f"margin must be a positive finite number or NaN, got {margin!r}")
    with np.errstate(invalid="ignore"):
        lower, upper = d + margin, d - margin
    p_lower = _one_sided(_finite_stand_in(lower), "greater")
    p_upper = _one_sided(_finite_stand_in(upper), "less")
    return max(p_lower, p_upper)


def effect_size(median_diff: float, baseline_median: float) -> float:
    """Median paired difference over the baseline's median (dimensionless), NaN if undefined."""
    if not (math.isfinite(median_diff) and math.isfinite(baseline_median)):
        return math.nan
    if baseline_median == 0.0:
        return math.nan
    return median_diff / abs(baseline_median)
