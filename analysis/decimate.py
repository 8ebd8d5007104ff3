"""Envelope (min/max) decimation of a line for plotting: fewer points, the same picture.

A line of N samples drawn into an axes W pixels wide shows at most about 2 W distinct
vertical extents; the other samples are painted over. :func:`envelope_indices` splits the
samples into ``n_buckets`` runs of consecutive samples and keeps, per run, the samples of
its minimum and its maximum, and the line's first and last samples, in their original
order: about two points per pixel when ``n_buckets`` is the axes' pixel width. The
decimated line is a subset of the original samples; its minimum, its maximum and the time
of its (first) maximum and minimum are those of the full line, so no peak, overshoot or
step edge is lost: a run that holds a step keeps both of its levels, and the line between
two runs joins their extremes, inside one pixel column.

Lines with non-finite values (a diverged run: NaN breaks the line in matplotlib) are not
decimated; neither are lines of at most ``2 n_buckets + 2`` samples.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["envelope_indices", "plot_envelope", "pixel_buckets"]


def envelope_indices(y: np.ndarray, n_buckets: int) -> np.ndarray:
    """Indices of the samples of ``y`` kept by min/max envelope decimation.

    Parameters
    ----------
    y : ndarray, shape (N,)
        The line's values (any unit), in the order of its abscissa.
    n_buckets : int
        The number of runs of consecutive samples, >= 1; about the pixel width of the axes.

    Returns
    -------
    ndarray of int, shape (M,)
        Increasing indices into ``y``, M <= 2 n_buckets + 2: ``0``, ``N - 1`` and per run
        ``[k0, k1)`` (``k = round(i N / n_buckets)``) ``k0 + argmin y[k0:k1]`` and
        ``k0 + argmax y[k0:k1]`` (the first of equal values); every index ``0 .. N-1`` when
        the line has non-finite values or at most ``2 n_buckets + 2`` samples.
    """
    values = np.asarray(y, dtype=float)
    if values.ndim != 1:
        raise ValueError(f"envelope_indices: y must be 1-D, got shape {values.shape}")
    if isinstance(n_buckets, bool) or not isinstance(n_buckets, (int, np.integer)) or n_buckets < 1:
        raise ValueError(f"envelope_indices: n_buckets must be an integer >= 1, got {n_buckets!r}")
    n = values.size
    if n <= 2 * n_buckets + 2 or not np.all(np.isfinite(values)):
        return np.arange(n)
    edges = np.linspace(0, n, n_buckets + 1).round().astype(np.intp)
    starts, stops = edges[:-1], edges[1:]
    width = int(np.max(stops - starts))
    # a (n_buckets, width) window per run, padded at the end with the run's last sample
    offsets = np.minimum(starts[:, None] + np.arange(width)[None, :], (stops - 1)[:, None])
    windows = values[offsets]
    lows = starts + np.argmin(windows, axis=1)
    highs = starts + np.argmax(windows, axis=1)
    kept = np.concatenate([[0, n - 1], lows, highs])
    return np.unique(kept)


def pixel_buckets(axes_width_inches: float, dpi: float) -> int:
    """The bucket count for an axes ``axes_width_inches`` wide at ``dpi`` dots per inch:
    its pixel width, rounded up (the line then keeps about two points per pixel)."""
    return max(1, math.ceil(axes_width_inches * dpi))


def plot_envelope(ax: Any, x: np.ndarray, y: np.ndarray, n_buckets: int | None,
                  **style: Any) -> Any:  # fmt: skip
    """``ax.plot(x, y, **style)`` with the samples of :func:`envelope_indices` only.

    ``n_buckets=None`` draws every sample. ``x`` must be increasing (a time axis).
    Returns the list of lines of ``ax.plot``.
    """
    x = np.asarray(x)
    y = np.asarray(y)
    if n_buckets is None:
        return ax.plot(x, y, **style)
    keep = envelope_indices(y, n_buckets)
    return ax.plot(x[keep], y[keep], **style)
