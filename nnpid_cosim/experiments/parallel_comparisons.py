"""The comparison rows of several row sets, scenario by scenario, on worker processes.

``reproduce`` compares NNPID-AC with every baseline once for the registered settings and
once per tuned setting and replicate
(:func:`~nnpid_cosim.experiments.report_settings.evaluate_pairs`): seven calls of
:func:`~nnpid_cosim.analysis.statistics.comparison_rows` on seven row sets. A row's
bootstrap is seeded by its scenario, joint, metric and baseline, not by the row set, so the
seven rows of one cell draw the same resamples: computed one after the other, the second to
the seventh find the draws' counts kept
(:func:`~nnpid_cosim.analysis.resampling.resample_counts`) and a row whose values are the
same (a controller whose settings are the same in two sets) is found whole
(:func:`~nnpid_cosim.analysis.comparisons.comparison_rows`' row cache). So the work is cut
by scenario, not by row set: each worker computes every row set's rows of its scenarios,
one scenario at a time. A scenario's rows are the same as in the call over every scenario
(its Holm families lie within the scenario), so the result is each call's rows, bit for bit.
The workers start from a fork server and ignore Ctrl-C (the caller's Ctrl-C cancels the
calls not started and lets the running ones end).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["Task", "comparison_rows_of"]


Task = tuple[Sequence[Mapping[str, Any]], dict[str, Any]]

_Rows = list[dict[str, Any]]

#: one scenario's calls: per task, its records and options of the scenario (None: no rows)
_Unit = list[tuple[Sequence[Mapping[str, Any]], dict[str, Any]] | None]


def _scenario_rows(unit: _Unit) -> list[_Rows]:
    """Each task's rows of one scenario, the tasks one after the other (module docstring)."""
    from nnpid_cosim.analysis.resampling import clear_resample_cache
    from nnpid_cosim.analysis.statistics import comparison_rows

    try:
        return [[] if call is None else comparison_rows(call[0], **call[1]) for call in unit]
    finally:
        clear_resample_cache()  # the next scenario's rows draw other resamples


def _whole(task: Task) -> _Rows:
    from nnpid_cosim.analysis.statistics import comparison_rows

    rows, options = task
    return comparison_rows(rows, **options)


def comparison_rows_of(tasks: Sequence[Task], jobs: int = 1) -> list[_Rows]:
    """``[comparison_rows(rows, **options) for rows, options in tasks]``, scenario by
    scenario (module docstring), on up to ``jobs`` worker processes (>= 1; 1 computes them
    in this process).

    Parameters
    ----------
    tasks : sequence of (rows, options)
        The metrics rows of each call and its keyword arguments (``plant``, ``setting``,
        ``replicate``...). A call whose ``family`` leaves out ``"scenario"`` is computed
        whole.
    jobs : int
        Worker processes.

    Returns
    -------
    list of list of dict
        Each task's comparison rows, in the order of ``tasks``.
    """
    from nnpid_cosim.analysis.comparisons import scenario_calls

    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    whole = [
        i for i, (_, o) in enumerate(tasks) if "scenario" not in o.get("family", ("scenario",))
    ]
    split = [i for i in range(len(tasks)) if i not in whole]
    calls = {i: {s: (r, o) for s, r, o in scenario_calls(tasks[i][0], **tasks[i][1])}
             for i in split}  # fmt: skip
    scenarios = sorted({s for found in calls.values() for s in found})
    units: list[_Unit] = [[calls[i].get(s) for i in split] for s in scenarios]
    # the largest scenarios first, so that the last to end is a small one
    size = {
        s: sum(len(c[0]) for c in u if c is not None) for s, u in zip(scenarios, units, strict=True)
    }
    order = sorted(range(len(units)), key=lambda k: -size[scenarios[k]])
    work: list[tuple[Any, Any]] = [(_scenario_rows, units[k]) for k in order]
    work += [(_whole, tasks[i]) for i in whole]
    found = _map(work, jobs)
    out: list[_Rows] = [[] for _ in tasks]
    per_scenario = dict(zip([scenarios[k] for k in order], found[: len(order)], strict=True))
    for position, i in enumerate(split):  # comparison_rows' order: the scenarios sorted
        out[i] = [row for s in scenarios for row in per_scenario[s][position]]
    for i, rows in zip(whole, found[len(order) :], strict=True):
        out[i] = rows
    return out


def _map(work: list[tuple[Any, Any]], jobs: int) -> list[Any]:
    """``[f(x) for f, x in work]``, on up to ``jobs`` worker processes, in that order."""
    if jobs == 1 or len(work) <= 1:
        return [f(x) for f, x in work]
    from concurrent.futures import ProcessPoolExecutor

    from nnpid_cosim.experiments.sweep.engines import _mp_context
    from nnpid_cosim.experiments.sweep.interrupt import ignore_sigint

    pool = ProcessPoolExecutor(
        max_workers=min(jobs, len(work)), mp_context=_mp_context(), initializer=ignore_sigint
    )
    try:
        futures = [pool.submit(f, x) for f, x in work]
        return [f.result() for f in futures]
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
