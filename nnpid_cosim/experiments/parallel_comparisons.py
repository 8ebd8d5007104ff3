"""The comparison rows of several independent row sets, computed on worker processes.

``reproduce`` compares NNPID-AC with every baseline once per tuned setting and replicate
(:func:`~nnpid_cosim.experiments.report_settings.evaluate_pairs`): six calls of
:func:`~nnpid_cosim.analysis.statistics.comparison_rows` on six row sets that share
nothing. Each call is deterministic (every cell's bootstrap is seeded by the cell), so
computing them in ``jobs`` processes gives the rows of the calls one after the other, bit for
bit, in about ``1 / jobs`` of the time. The workers start from a fork server and ignore
Ctrl-C (the caller's Ctrl-C cancels the calls not started and lets the running ones end).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["Task", "comparison_rows_of"]


Task = tuple[Sequence[Mapping[str, Any]], dict[str, Any]]


def _rows(group: Sequence[Task]) -> list[list[dict[str, Any]]]:
    from nnpid_cosim.analysis.statistics import comparison_rows

    return [comparison_rows(rows, **options) for rows, options in group]


def comparison_rows_of(
    tasks: Sequence[Task], jobs: int = 1, together: Sequence[Sequence[int]] = ()
) -> list[list[dict[str, Any]]]:
    """``[comparison_rows(rows, **options) for rows, options in tasks]``, on up to ``jobs``
    worker processes (>= 1; 1, or a single task, computes them in this process).

    Parameters
    ----------
    tasks : sequence of (rows, options)
        The metrics rows of each call and its keyword arguments (``plant``, ``setting``,
        ``replicate``...).
    jobs : int
        Worker processes.
    together : sequence of sequence of int
        Groups of task indices computed by one worker one after the other (calls that share
        most cells: the second finds them in the worker's row cache); every other task is
        a group of its own.

    Returns
    -------
    list of list of dict
        Each task's comparison rows, in the order of ``tasks``.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    grouped = {i for group in together for i in group}
    groups = [list(g) for g in together] + [[i] for i in range(len(tasks)) if i not in grouped]
    if jobs == 1 or len(groups) <= 1:
        return _rows(tasks)
    from concurrent.futures import ProcessPoolExecutor

    from nnpid_cosim.experiments.sweep.engines import _mp_context
    from nnpid_cosim.experiments.sweep.interrupt import ignore_sigint

    pool = ProcessPoolExecutor(
        max_workers=min(jobs, len(groups)), mp_context=_mp_context(), initializer=ignore_sigint
    )
    try:
        found = list(pool.map(_rows, [[tasks[i] for i in g] for g in groups]))
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    out: list[list[dict[str, Any]]] = [[] for _ in tasks]
    for group, rows in zip(groups, found, strict=True):
        for i, r in zip(group, rows, strict=True):
            out[i] = r
    return out
