"""Bounds at the edge: a run too long to hold in memory is refused before it starts.

A run keeps every sample of every signal in memory (8 bytes per element per sample):
``t_end = 1e12`` s in steps of 1 ms would ask numpy for 64 PiB and fail with its own
message, deep inside. :func:`check_run_size` refuses, before anything is allocated, a
run of more than :data:`MAX_SAMPLES` samples (default 10^8) or one whose samples would
not fit in this machine's physical memory, naming the numbers.
"""

from __future__ import annotations

import os

from .errors import DiagramError

__all__ = ["MAX_SAMPLES", "check_run_size", "physical_memory_bytes"]

#: the most samples (time points) one run may have
MAX_SAMPLES = 10**8


def physical_memory_bytes() -> int | None:
    """This machine's physical memory (bytes), or None where the system does not say."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):  # not POSIX
        return None


def check_run_size(
    span_s: float, step_s: float, width: int, *, max_samples: int = MAX_SAMPLES
) -> int:
    """The number of samples of a run, after refusing one that is too long.

    Parameters
    ----------
    span_s : float
        ``t_end - t0`` (s).
    step_s : float
        The step h (s).
    width : int
        Elements kept per sample (every output port element, plus the time), so the run
        holds ``8 * width * samples`` bytes.
    max_samples : int
        The limit (default :data:`MAX_SAMPLES`, 10^8 samples).

    Returns
    -------
    int
        ``round(span_s / step_s) + 1`` samples.

    Raises
    ------
    DiagramError
        Over ``max_samples``, or over the physical memory, with both numbers.
    """
    ratio = span_s / step_s
    samples = float("inf") if ratio != ratio or ratio > 1e300 else round(ratio) + 1
    what = f"t_end - t0 = {span_s:g} s in steps of {step_s:g} s"
    if samples > max_samples:
        shown = f"{samples:.3g}" if samples >= 1e15 else f"{samples:,}"
        raise DiagramError(
            [
                f"the run would have {shown} samples ({what}), over the limit of "
                f"{max_samples:,} samples; use a longer step or a shorter t_end"
            ]
        )
    need = 8 * max(int(width), 1) * int(samples)
    memory = physical_memory_bytes()
    if memory is not None and need > memory:
        raise DiagramError(
            [
                f"the run would hold {need / 2**30:.3g} GiB of samples ({int(samples):,} "
                f"samples of {width} values, {what}), more than this machine's "
                f"{memory / 2**30:.3g} GiB of memory; record fewer signals (record=...), use "
                "a longer step or a shorter t_end"
            ]
        )
    return int(samples)
