"""The cached signed-rank p-value against ``scipy.stats.wilcoxon`` itself, bit for bit.

Every p-value is compared as a bit pattern (``np.float64(p).view(np.int64)``) with a direct
call of the installed scipy: samples of 1 to 60 differences, continuous, with ties, with
zeros, all zero, with the large +-inf stand-ins, for every alternative. Each sample is
followed by a twin with the same key and other values (shuffled, every magnitude moved to
another value of the same rank): the twin is answered from the cache, so a key that missed
something scipy reads would give a wrong twin. ``signed_rank_p`` and ``tost_p`` are compared
the same way with their definitions before the cache (scipy called on every sample).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy import stats

from nnpid_cosim.analysis import signed_rank
from nnpid_cosim.analysis.equivalence import tost_p
from nnpid_cosim.analysis.signed_rank import (
    ALTERNATIVES,
    clear_cache,
    signed_rank_key,
    signed_rank_pvalue,
)
from nnpid_cosim.analysis.statistics import signed_rank_p


def _bits(x: float) -> int:
    return int(np.float64(x).view(np.int64))


def _scipy(d: np.ndarray, alternative: str) -> float:
    return float(stats.wilcoxon(d, zero_method="wilcox", alternative=alternative).pvalue)


def _sample(rng: np.random.Generator, n: int) -> np.ndarray:
    """n differences of one of six kinds (continuous, tied, zeros, stand-ins, all zero).

    A sample with ties or zeros and n <= 13 takes scipy's permutation test over all 2^n sign
    flips (2 s of scipy at n = 13): such samples get n <= 5 here."""
    kind = int(rng.integers(0, 6))
    if kind == 0:
        return rng.normal(size=n)
    if n <= 13:
        n = int(rng.integers(1, 6))
    if kind == 1:
        return rng.integers(-3, 4, size=n).astype(float)  # ties and zeros
    if kind == 2:
        return np.round(rng.normal(size=n), 1)  # some ties
    if kind == 3:  # large stand-ins of +-inf beside small values
        return rng.choice([0.0, 0.25, -0.25, 1.5, -3.0, 1e300, -1e300], size=n)
    if kind == 4:
        d = rng.normal(size=n)
        d[rng.random(n) < 0.3] = 0.0
        return d
    return np.zeros(n)


def _twin(rng: np.random.Generator, d: np.ndarray) -> np.ndarray:
    """Another sample with the same key: shuffled, each |d| replaced by a new value of the
    same rank among the distinct magnitudes (ties kept tied), signs and zeros kept."""
    magnitudes = np.unique(np.abs(d[d != 0.0]))
    new = np.sort(rng.uniform(0.5, 50.0, size=magnitudes.size))
    while np.unique(new).size < new.size:  # pragma: no cover - a repeated draw
        new = np.sort(rng.uniform(0.5, 50.0, size=magnitudes.size))
    moved = np.zeros_like(d)
    nonzero = d != 0.0
    moved[nonzero] = np.sign(d[nonzero]) * new[np.searchsorted(magnitudes, np.abs(d[nonzero]))]
    return moved[rng.permutation(d.size)]


def test_the_cached_p_value_is_scipys_bit_for_bit() -> None:
    clear_cache()
    rng = np.random.default_rng(20)
    checked = {"exact": 0, "permutation": 0, "normal": 0, "twins": 0, "all zero": 0}
    for _ in range(600):
        n = int(rng.integers(1, 61))
        d = _sample(rng, n)
        alternative = ALTERNATIVES[int(rng.integers(0, 3))]
        for i, sample in enumerate((d, _twin(rng, d))):
            if not np.any(sample):  # scipy's own answer: NaN, 1, or an error for n = 1
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)  # 0 / 0 in scipy
                    if sample.size == 1:
                        with pytest.raises(ValueError, match="two or more observations"):
                            signed_rank_pvalue(sample, alternative)
                        continue
                    got = signed_rank_pvalue(sample, alternative)
                    expected = _scipy(sample, alternative)
                assert _bits(got) == _bits(expected)
                checked["all zero"] += 1
                continue
            got = signed_rank_pvalue(sample, alternative)
            assert _bits(got) == _bits(_scipy(sample, alternative)), (sample, alternative)
            n = sample.size
            n_zero = int(np.sum(sample == 0.0))
            ties = np.unique(np.abs(sample[sample != 0.0])).size < n - n_zero
            method = (
                "exact" if n <= 50 and not (ties or n_zero)
                else "permutation" if n <= 13 else "normal"
            )  # fmt: skip
            checked[method] += 1
            checked["twins"] += i
    # every method of scipy's "auto" seen, and the twins answered from the cache
    assert min(checked.values()) > 10, checked
    assert len(signed_rank._cache) < 2 * 600


def test_the_key_reads_ties_zeros_and_the_rank_sum() -> None:
    d = np.array([0.0, 2.0, -2.0, 0.5, -0.0, 3.0])
    n, n_zero, sizes, twice_r_plus, alternative = signed_rank_key(d, "less")
    # nonzero |d| = 2, 2, 0.5, 3: ranks 2.5, 2.5, 1, 4; r+ = 2.5 + 1 + 4
    assert (n, n_zero, twice_r_plus, alternative) == (6, 2, 15, "less")
    assert stats.wilcoxon(d, zero_method="wilcox", alternative="less").statistic == 7.5
    assert sizes == (1, 2, 1)


def test_a_wrong_alternative_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match=r"alternative must be one of \['two-sided', 'greater'"):
        signed_rank_pvalue(np.ones(3), "bigger")


def _signed_rank_p_before(d: np.ndarray) -> float:
    """signed_rank_p as it was: scipy called on every sample."""
    if not np.any(d != 0.0):
        return 1.0
    finite_max = np.max(np.abs(d[np.isfinite(d)]), initial=0.0)
    d = np.where(np.isinf(d), np.sign(d) * (2.0 * finite_max + 1.0), d)
    return _scipy(d, "two-sided")


def _tost_p_before(d: np.ndarray, margin: float) -> float:
    """tost_p as it was: two scipy calls on every sample."""
    if math.isnan(margin):
        return 1.0

    def stand_in(x: np.ndarray) -> np.ndarray:
        finite_max = np.max(np.abs(x[np.isfinite(x)]), initial=0.0)
        return np.where(np.isinf(x), np.sign(x) * (2.0 * finite_max + 1.0), x)

    def one_sided(x: np.ndarray, alternative: str) -> float:
        return 1.0 if not np.any(x != 0.0) else _scipy(x, alternative)

    with np.errstate(invalid="ignore"):
        lower, upper = d + margin, d - margin
    return max(one_sided(stand_in(lower), "greater"), one_sided(stand_in(upper), "less"))


def test_signed_rank_p_and_tost_p_keep_their_values_bit_for_bit() -> None:
    clear_cache()
    rng = np.random.default_rng(9)
    for _ in range(300):
        n = int(rng.integers(14, 40)) if rng.random() < 0.9 else int(rng.integers(1, 7))
        d = np.round(rng.normal(scale=0.03, size=n), 2)
        d[rng.random(n) < 0.15] = math.inf
        d[rng.random(n) < 0.1] = -math.inf
        d[rng.random(n) < 0.1] = 0.0
        margin = [0.02, 0.01, math.nan][int(rng.integers(0, 3))]
        assert _bits(signed_rank_p(d)) == _bits(_signed_rank_p_before(d)), d
        assert _bits(tost_p(d, margin)) == _bits(_tost_p_before(d, margin)), (d, margin)
    assert signed_rank_p(np.zeros(7)) == 1.0
    assert tost_p(np.full(5, 0.02), 0.02) == 1.0  # every difference on the upper margin
