"""The bootstrap's resamples as counts, and the medians of a sample's resamples from them.

A bootstrap resample of a sample of n values is n draws of an index with replacement
(``numpy.random.default_rng(seed).integers(0, n, size=(B, n))``, B resamples). Its median
depends on the draws only through how often each index was drawn: with the sample sorted,
:math:`v_{(0)} \\le \\dots \\le v_{(n-1)}` (stable order ``o``), and :math:`c_{bj}` the
number of times resample b drew index j, the sorted resample's k-th value (0-based) is
:math:`v_{(p)}`, where :math:`p = \\#\\{i : \\sum_{m \\le i} c_{b\\,o_m} \\le k\\}` is the
number of leading sorted positions whose cumulated counts do not exceed k. The median is
the value at :math:`k = (n-1)/2` (n odd) or the mean of those at :math:`n/2 - 1` and
:math:`n/2` (n even; the one value where both are equal, so that ``-inf`` and ``+inf``
stay themselves). These are the same floats as sorting every resample, for any sample
whose equal values are the same float (``0.0`` and ``-0.0`` are equal but not the same: a
sort orders them as it likes, so the caller sorts such a sample's resamples itself).

The counts depend on the seed, n and B only, not on the values: ``comparisons.csv``
seeds a row by its scenario, joint, metric and baseline, so the rows of every tuned
setting and replicate that share those draw the same resamples. :func:`resample_counts`
keeps the counts of the last :data:`RESAMPLE_CACHE_SIZE` seeds: the second setting's row
costs one pass over the counts (about 0.6 ms for n = 20 and B = 10,000 on a 2-core AMD
EPYC) instead of the draws, the counts and the pass (about 2.2 ms; sorting every resample
took 4-5 ms).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence

import numpy as np

__all__ = ["RESAMPLE_CACHE_SIZE", "resample_counts", "resample_medians", "clear_resample_cache"]

#: seeds whose resample counts are kept (n = 20, B = 10,000: 200 kB each, 100 MB in all)
RESAMPLE_CACHE_SIZE: int = 512

_Key = tuple[object, int, int]
_cache: OrderedDict[_Key, np.ndarray] = OrderedDict()


def _seed_key(seed: int | Sequence[int]) -> object:
    return int(seed) if isinstance(seed, int | np.integer) else tuple(int(s) for s in seed)


def resample_counts(seed: int | Sequence[int], n: int, n_resamples: int) -> np.ndarray:
    """How often each of ``n`` indices is drawn by each of ``n_resamples`` resamples.

    Parameters
    ----------
    seed : int or sequence of int
        Seed of ``numpy.random.default_rng``; the draws are
        ``default_rng(seed).integers(0, n, size=(n_resamples, n))``, one row per resample.
    n : int
        Sample size (>= 1).
    n_resamples : int
        Resamples B (>= 1).

    Returns
    -------
    numpy.ndarray, shape (n, n_resamples)
        ``counts[j, b]``: draws of index j in resample b (uint8 for n < 256, int32 else);
        each column sums to n. Read-only: the same array serves every call with this seed.
    """
    key = (_seed_key(seed), int(n), int(n_resamples))
    found = _cache.get(key)
    if found is not None:
        _cache.move_to_end(key)
        return found
    draws = np.random.default_rng(seed).integers(0, n, size=(n_resamples, n))
    draws *= n_resamples  # index j of resample b counted at j * B + b
    draws += np.arange(n_resamples)[:, None]
    counts = np.bincount(draws.ravel(), minlength=n * n_resamples).reshape(n, n_resamples)
    counts = counts.astype(np.uint8 if n < 256 else np.int32)
    counts.flags.writeable = False
    _cache[key] = counts
    if len(_cache) > RESAMPLE_CACHE_SIZE:
        _cache.popitem(last=False)
    return counts


def resample_medians(values: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """The median of each resample of ``values`` drawn as ``counts`` (module docstring).

    Parameters
    ----------
    values : numpy.ndarray, shape (n,)
        The sample (any units; +-inf allowed, NaN not; no mix of 0.0 and -0.0).
    counts : numpy.ndarray, shape (n, B)
        :func:`resample_counts` of the resampling.

    Returns
    -------
    numpy.ndarray, shape (B,)
        Each resample's median, the same floats as the median of its sorted values.
    """
    n, n_resamples = counts.shape
    order = np.argsort(values, kind="stable")
    sorted_values = values[order]
    ranks = (n // 2,) if n % 2 else (n // 2 - 1, n // 2)
    small: type[np.signedinteger] = np.int16 if n < 2**15 else np.int64
    cumulated: np.ndarray = np.zeros(n_resamples, dtype=small)
    positions: list[np.ndarray] = [np.zeros(n_resamples, dtype=small) for _ in ranks]
    for j in order:  # the sorted positions in turn: cumulated counts, positions below each rank
        cumulated += counts[j]
        for position, rank in zip(positions, ranks, strict=True):
            position += cumulated <= rank
    if n % 2:
        return sorted_values[positions[0]]
    a, b = sorted_values[positions[0]], sorted_values[positions[1]]
    with np.errstate(invalid="ignore"):
        mid = 0.5 * (a + b)
    return np.where(a == b, a, mid)


def clear_resample_cache() -> None:
    """Forget every kept resample count (the next call of each seed draws again)."""
    _cache.clear()
