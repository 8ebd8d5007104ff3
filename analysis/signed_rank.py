"""The Wilcoxon signed-rank p-value of ``scipy.stats.wilcoxon``, bit for bit, cached by what it
depends on.

A report compares tens of thousands of samples of 20 differences; one call of
``scipy.stats.wilcoxon`` costs about 1.4 ms, most of it input handling. Its p-value
(``zero_method="wilcox"``, ``method="auto"``, the continuity correction on) is a function of

- the sample size n (the zeros included: n > 50 switches to the normal approximation and
  n <= 13 allows the permutation test),
- the number of zero differences z (dropped from the ranks, but they decide the method),
- the tie structure of the nonzero :math:`|d_i|`: the sizes :math:`t_1, t_2, \\dots` of the
  groups of equal values in ascending order, which fix the average ranks
  :math:`R = s_k + (t_k + 1)/2` of the k-th group (:math:`s_k` values below it),
- the statistic :math:`r_+ = \\sum_{d_i > 0} R_i` (a multiple of 1/2; kept as the integer
  :math:`2 r_+`, so exact),
- and the alternative.

Each of scipy's three methods reads only these: the exact null distribution of
:math:`r_+` (n <= 50, no ties, no zeros) needs n and :math:`r_+`; the permutation test over
all :math:`2^n` sign flips (ties or zeros, n <= 13) needs the ranks and :math:`r_+`; the
normal approximation needs :math:`r_+`, the count of nonzero differences and the tie
correction :math:`\\sum_k (t_k^3 - t_k)`. The key (n, z, :math:`t_1, t_2, \\dots`,
:math:`2 r_+`, alternative) costs a sort of n Python floats (about 20 us for n = 20);
:func:`signed_rank_pvalue` calls scipy once per key, on the first sample with that key, and
answers every later sample with the same key from a bounded cache (least recently used
first out). The floating-point
operations scipy performs on a key's samples are the same (ranks and rank sums are
multiples of 1/2, exact in float64), so the p-value is the same number, bit for bit: the
tests compare it with a direct call of the installed scipy as bit patterns, so a scipy
version whose p-value needed more than the key would fail them.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

__all__ = ["ALTERNATIVES", "CACHE_SIZE", "signed_rank_key", "signed_rank_pvalue", "clear_cache"]

#: The alternatives of ``scipy.stats.wilcoxon``.
ALTERNATIVES: tuple[str, ...] = ("two-sided", "greater", "less")

#: Keys kept in the cache (each a few hundred bytes).
CACHE_SIZE: int = 1 << 16

_cache: OrderedDict[tuple[int, int, tuple, int, str], float] = OrderedDict()


def signed_rank_key(d: np.ndarray, alternative: str) -> tuple[int, int, tuple, int, str]:
    """What the signed-rank p-value of ``d`` depends on: (n, z, tie sizes, 2 r+, alternative).

    Parameters
    ----------
    d : numpy.ndarray, shape (n,)
        Differences (float64, no NaN; any units).
    alternative : str
        One of :data:`ALTERNATIVES`.

    Returns
    -------
    tuple
        n; the number z of zero differences; the sizes :math:`t_k` of the groups of equal
        nonzero :math:`|d_i|` in ascending order (a tuple); :math:`2 r_+` with
        :math:`r_+` the sum of the average ranks of the positive differences; the
        alternative.
    """
    pairs = sorted((abs(v), v > 0.0) for v in d.tolist() if v != 0.0)  # (|d|, positive)
    sizes: list[int] = []
    twice_r_plus = 0
    start = 0
    while start < len(pairs):
        end = start + 1
        while end < len(pairs) and pairs[end][0] == pairs[start][0]:
            end += 1
        size = end - start
        positive = sum(1 for k in range(start, end) if pairs[k][1])
        twice_r_plus += positive * (2 * start + size + 1)  # 2 x the group's average rank
        sizes.append(size)
        start = end
    return (int(d.size), int(d.size) - len(pairs), tuple(sizes), twice_r_plus, alternative)


def signed_rank_pvalue(d: np.ndarray, alternative: str = "two-sided") -> float:
    """``scipy.stats.wilcoxon(d, zero_method="wilcox", alternative=alternative).pvalue``.

    Parameters
    ----------
    d : numpy.ndarray, shape (n,)
        Differences about 0 (float64; any units). A sample with NaN, or with no nonzero
        difference (scipy: 1 or NaN with a warning), is passed to scipy uncached.
    alternative : str
        ``"two-sided"``, ``"greater"`` (the differences tend to be above 0) or ``"less"``.

    Returns
    -------
    float
        scipy's p-value, the same float64 (module docstring).
    """
    if alternative not in ALTERNATIVES:
        raise ValueError(f"alternative must be one of {list(ALTERNATIVES)}, got {alternative!r}")
    d = np.asarray(d, dtype=float)
    if d.ndim != 1 or np.isnan(d).any() or not np.any(d):
        return _scipy_p(d, alternative)  # scipy's own answer and warnings, uncached
    key = signed_rank_key(d, alternative)
    found = _cache.get(key)
    if found is not None:
        _cache.move_to_end(key)
        return found
    p = _scipy_p(d, alternative)
    _cache[key] = p
    if len(_cache) > CACHE_SIZE:
        _cache.popitem(last=False)
    return p


def clear_cache() -> None:
    """Forget every cached p-value (the next sample of each key calls scipy)."""
    _cache.clear()


def _scipy_p(d: np.ndarray, alternative: str) -> float:
    from scipy import stats  # on first use: importing scipy.stats costs about a second

    return float(stats.wilcoxon(d, zero_method="wilcox", alternative=alternative).pvalue)
