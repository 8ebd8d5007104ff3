"""The bootstrap's resample counts and the medians read from them (analysis.resampling)."""

from __future__ import annotations

import numpy as np
import pytest

from nnpid_cosim.analysis import paired
from nnpid_cosim.analysis.resampling import (
    RESAMPLE_CACHE_SIZE,
    clear_resample_cache,
    resample_counts,
    resample_medians,
)


def _sorted_medians(values: np.ndarray, seed, n_resamples: int) -> np.ndarray:
    """The definition: draw the resamples, sort each, take its median."""
    draws = np.random.default_rng(seed).integers(0, values.size, size=(n_resamples, values.size))
    return paired._medians(values[draws])


def test_the_counts_are_the_draws_of_the_seeded_generator() -> None:
    clear_resample_cache()
    counts = resample_counts([7, 3], 6, 500)
    draws = np.random.default_rng([7, 3]).integers(0, 6, size=(500, 6))
    assert counts.shape == (6, 500)
    expected = np.stack([(draws == j).sum(axis=1) for j in range(6)])
    np.testing.assert_array_equal(counts, expected)
    assert np.all(counts.sum(axis=0) == 6)  # n draws per resample


def test_a_seed_s_counts_are_kept_read_only_and_forgotten_when_cleared() -> None:
    clear_resample_cache()
    first = resample_counts(11, 20, 1000)
    assert resample_counts(11, 20, 1000) is first  # kept
    assert resample_counts(12, 20, 1000) is not first  # another seed, other draws
    with pytest.raises(ValueError, match="read-only"):
        first[0, 0] = 3
    clear_resample_cache()
    again = resample_counts(11, 20, 1000)
    assert again is not first
    np.testing.assert_array_equal(again, first)


def test_the_kept_counts_are_bounded() -> None:
    clear_resample_cache()
    first = resample_counts(0, 3, 100)
    for seed in range(1, RESAMPLE_CACHE_SIZE + 1):
        resample_counts(seed, 3, 100)
    assert resample_counts(0, 3, 100) is not first  # the oldest was dropped


@pytest.mark.parametrize("n", [1, 2, 3, 7, 8, 19, 20, 21])
@pytest.mark.parametrize("kind", ["normal", "ties", "inf", "both-infs"])
def test_the_medians_are_those_of_the_sorted_resamples(n: int, kind: str) -> None:
    rng = np.random.default_rng(n)
    values = rng.normal(size=n)
    if kind == "ties":
        values = np.round(values)
        values[values == 0.0] = 0.0  # one zero (a sort may order 0.0 and -0.0 either way)
    elif kind == "inf":
        values[rng.random(n) < 0.3] = np.inf
    elif kind == "both-infs":
        values[rng.random(n) < 0.3] = np.inf
        values[rng.random(n) < 0.3] = -np.inf
    seed = [n, len(kind)]
    found = resample_medians(values, resample_counts(seed, n, 2000))
    expected = _sorted_medians(values, seed, 2000)
    # the same floats (NaN where the middle pair is -inf and +inf)
    np.testing.assert_array_equal(found, expected)


def test_the_bootstrap_interval_is_the_one_of_sorted_resamples() -> None:
    values = np.random.default_rng(4).lognormal(size=20)
    interval = paired.bootstrap_median_ci(values, n_resamples=4000, seed=[0, 9])
    medians = np.sort(_sorted_medians(values, [0, 9], 4000))
    assert (interval.low, interval.high) == (float(medians[99]), float(medians[3899]))
