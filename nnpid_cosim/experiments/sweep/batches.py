"""The runs of a campaign in batches: consecutive runs that share a diagram structure go to a
worker together and run in one call of its compiled loop.

Two runs share a structure when their configurations differ only in the seed (the
controller's initial weights and the measurement noise's seed): the same scenario and
conditions, controller and settings, plant and mode. :func:`plan_units` cuts the runs of a
campaign, in their order, into units: a unit holds consecutive runs of one structure (at
most ``batch_size``, and few enough that ``jobs`` workers share a lone structure), or one
run. :func:`run_unit` runs a unit of several runs with
:func:`~nnpid_cosim.experiments.scenario_batch.run_scenario_batch` (one diagram, its runs
variants of it: :meth:`~nnpid_cosim.diagram.Diagram.run_batch`) and measures each as
:func:`~nnpid_cosim.experiments.sweep.worker.run_config` does; every result equals the
run's own ``run_config`` bit for bit (``tests/test_sweep_batches.py``).

Runs on the FMU plant and runs in ``"normal"`` mode are never batched (a batch in normal
mode is the runs one after the other: nothing to gain). When the batch cannot be run as a
whole (it raises, for example a controller that refuses a seed variant), each of its runs is
run on its own, so a run's error is its own.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Sequence
from typing import Any

from nnpid_cosim.constants import STEP
from nnpid_cosim.experiments.sweep.expand import RunConfig
from nnpid_cosim.experiments.sweep.worker import (
    _RUN_LOCK,
    RunResult,
    fault_file,
    measure_run,
    run_config,
)

__all__ = [
    "BATCH_SIZE",
    "TraceTarget",
    "Unit",
    "batch_key",
    "plan_units",
    "run_unit",
    "run_unit_in_pool",
]

#: the most runs of one structure a worker runs in one call (default of ``batch_size``)
BATCH_SIZE = 32

#: consecutive runs that a worker runs together
Unit = tuple[RunConfig, ...]


def batch_key(config: RunConfig) -> str | None:
    """What a run shares with the runs it may be batched with (all but its seed), or None
    for a run that is run on its own (the FMU plant, ``mode="normal"``)."""
    if config.plant != "analytical" or config.mode == "normal":
        return None
    identity = config.identity()
    identity.pop("seed")
    identity["mode"] = config.mode
    identity["controller_options"] = [list(o) for o in config.controller_options]
    return json.dumps(identity, sort_keys=True, default=str)


def _group(configs: Sequence[RunConfig]) -> list[list[RunConfig]]:
    """The runs cut into groups of consecutive runs with the same :func:`batch_key`."""
    groups: list[list[RunConfig]] = []
    last: Any = object()
    for config in configs:
        key = batch_key(config)
        if key is not None and key == last:
            groups[-1].append(config)
        else:
            groups.append([config])
        last = key
    return groups


def plan_units(
    configs: Sequence[RunConfig], batch_size: int = BATCH_SIZE, jobs: int = 1
) -> list[Unit]:
    """The runs, in their order, cut into units for the workers.

    Parameters
    ----------
    configs : sequence of RunConfig
        The runs.
    batch_size : int
        The most runs in a unit (>= 1; 1: every run on its own, as before batches).
    jobs : int
        Workers that share the units (>= 1): a group of ``g`` runs of one structure is cut
        into units of at most ``ceil(g / jobs)`` runs, so that one structure keeps every
        worker busy.

    Returns
    -------
    list of tuple of RunConfig
        Every run once, in the order of ``configs``.
    """
    for name, value in (("batch_size", batch_size), ("jobs", jobs)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    units: list[Unit] = []
    for group in _group(configs):
        size = max(1, min(batch_size, math.ceil(len(group) / jobs)))
        units += [tuple(group[i : i + size]) for i in range(0, len(group), size)]
    return units


def _run_batch(unit: Unit) -> tuple[list[Any] | None, float]:
    """The ScenarioRuns of the unit's seeds (None when the batch raised) and its wall time."""
    from nnpid_cosim.experiments.scenario_batch import run_scenario_batch

    first = unit[0]
    start = time.perf_counter()
    try:
        runs = run_scenario_batch(
            first.scenario_object(), first.controller, [c.seed for c in unit],
            plant=first.plant, t_end=first.t_end, step=STEP, fmu_path=first.fmu_path,
            controller_options=dict(first.controller_options), mode=first.mode,
        )  # fmt: skip
    except Exception:  # noqa: BLE001 - each run is then run on its own, with its own error
        runs = None
    return runs, time.perf_counter() - start


#: where a worker writes the traces itself: (the campaign folder, the trace naming of
#: :func:`~nnpid_cosim.experiments.sweep.trace_names.trace_path`)
TraceTarget = tuple[str, str]


def _write_traces(results: list[RunResult], target: TraceTarget) -> list[RunResult]:
    """Write each result's trace where the campaign keeps it and drop it from the result
    (the campaign's master then has only the rows to store)."""
    from nnpid_cosim.experiments.sweep.trace_names import trace_path
    from nnpid_cosim.traces import write_trace

    root, naming = target
    for result in results:
        if result.trace is None:
            continue
        path = write_trace(trace_path(root, result.config, naming), result.trace)
        if result.detail:
            result.detail = json.dumps({**json.loads(result.detail), "trace": str(path)})
        result.trace = None
        result.trace_written = True
    return results


def run_unit(
    unit: Unit, with_trace: bool = False, trace_to: TraceTarget | None = None
) -> list[RunResult]:
    """Run the runs of a unit and measure each (never raises).

    A unit of one run is :func:`~nnpid_cosim.experiments.sweep.worker.run_config`. A unit
    of several runs (one structure, see :func:`batch_key`) runs as one batch; each run's
    ``wall_time_s`` is then the batch's wall time (building the diagram included) divided
    by its number of runs.

    Parameters
    ----------
    unit : tuple of RunConfig
        Runs of one structure (:func:`plan_units`).
    with_trace : bool
        Also take each run's sampled trace.
    trace_to : (str, str), optional
        Write the traces here (the campaign folder and its trace naming) instead of
        returning them: the workers share the CSV formatting, a few tens of ms a run.

    Returns
    -------
    list of RunResult
        One per run, in the unit's order.
    """
    if len(unit) == 1:
        results = [run_config(unit[0], with_trace)]
    else:
        with _RUN_LOCK:
            runs, seconds = _run_batch(unit)
        if runs is None:
            results = [run_config(config, with_trace) for config in unit]
        else:
            each = seconds / len(unit)
            results = [measure_run(c, r, with_trace, each) for c, r in zip(unit, runs, strict=True)]
    return results if trace_to is None else _write_traces(results, trace_to)


def run_unit_in_pool(
    unit: Unit, with_trace: bool, fault_dir: str, trace_to: TraceTarget | None = None
) -> list[RunResult]:
    """:func:`run_unit` in a pool worker that leaves a record if the process dies: as
    :func:`~nnpid_cosim.experiments.sweep.worker.run_config_in_pool`, the fault file named
    by the unit's first run."""
    import faulthandler

    path = fault_file(fault_dir, unit[0].run_id, os.getpid())
    with path.open("w") as handle:
        faulthandler.enable(file=handle, all_threads=False)
        try:
            results = run_unit(unit, with_trace, trace_to)
        finally:
            faulthandler.disable()
    path.unlink(missing_ok=True)
    return results
