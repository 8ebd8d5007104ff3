"""Small helpers shared by the block library: parameter vectors and event times."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["TIME_TOLERANCE", "as_vector", "check_width", "common_width", "time_reached"]

#: Relative tolerance (times max(1 s, |t_event|)) under which a sample time counts as having
#: reached an event time. The master computes t = t0 + k*h, so a step at 0.5 s with h = 1 ms
#: lands on k = 500 up to one rounding error; this tolerance absorbs that rounding and nothing
#: else (it is 1e-6 of the smallest sensible step).
TIME_TOLERANCE: float = 1e-12


def time_reached(t: float, t_event: float) -> bool:
    """Return whether the sample time ``t`` (s) is at or after ``t_event`` (s).

    ``t`` equal to ``t_event`` up to rounding (relative :data:`TIME_TOLERANCE`) counts as
    reached, so an event placed on a sample is applied at exactly that sample.
    """
    return t >= t_event - TIME_TOLERANCE * max(1.0, abs(t_event))


def check_width(width: int, name: str) -> int:
    """Return ``width`` as an ``int`` after checking it is an integer >= 1."""
    if isinstance(width, bool) or not isinstance(width, (int, np.integer)) or width < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {width!r}")
    return int(width)


def as_vector(
    value: float | Sequence[float] | np.ndarray, width: int | None, name: str
) -> np.ndarray:
    """Return ``value`` as a finite 1-D float array of ``width`` elements.

    A scalar is repeated ``width`` times; a sequence must have exactly ``width`` elements (any
    length when ``width`` is None). Raises ``ValueError`` naming the parameter otherwise.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number or a list of numbers, got {value!r}") from exc
    if arr.ndim == 0:
        arr = np.full(1 if width is None else width, float(arr))
    elif arr.ndim != 1:
        raise ValueError(f"{name} must be a scalar or a 1-D list, got shape {arr.shape}")
    elif width is not None and arr.size != width:
        raise ValueError(f"{name} has {arr.size} elements, expected {width} (or a scalar)")
    if arr.size == 0:
        raise ValueError(f"{name} must not be empty")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def common_width(name: str, **values: object) -> int:
    """Return the common length of the non-scalar ``values`` (1 if all are scalars)."""
    widths = {k: np.size(v) for k, v in values.items() if np.ndim(v) > 0}
    distinct = set(widths.values())
    if len(distinct) > 1:
        listed = ", ".join(f"{k} has {w}" for k, w in widths.items())
        raise ValueError(f"{name}: parameters have different lengths ({listed})")
    return distinct.pop() if distinct else 1
