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

Where the code is
    This module is the entry point and re-exports every name: the building blocks
    (intervals, tests, Holm, verdicts) are :mod:`~nnpid_cosim.analysis.paired`'s, the rows of
    ``comparisons.csv`` :mod:`~nnpid_cosim.analysis.comparisons`', the signed-rank p-value
    (``scipy.stats.wilcoxon``'s, bit for bit, cached by what it depends on)
    :mod:`~nnpid_cosim.analysis.signed_rank`'s.
"""

from __future__ import annotations

from .comparisons import COMPARISON_COLUMNS, comparison_rows
from .paired import (
    ALPHA,
    BOOTSTRAP_RESAMPLES,
    LOWER_IS_BETTER,
    VERDICTS,
    Comparison,
    MedianInterval,
    bootstrap_median_ci,
    compare,
    holm,
    signed_rank_p,
    verdict,
)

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
