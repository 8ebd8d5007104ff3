"""``Diagram.run_batch``: many variants of one diagram structure in one call of its loop.

Each variant (``{"block.setting": value}``, see :mod:`.variants`) is applied to the blocks,
the blocks are initialised and their symbolic forms taken (the initial states and the
parameter vectors: all that differs between variants), and the variant undone. The runs
that share a compiled loop (the same structure) then run in one call of its C batch entry
(``jobs`` threads split them: the call releases the GIL). Each run's record is checked and
its result built as :meth:`Diagram.run` does, with the variant applied again meanwhile (the
watches are called on the block with the variant's settings), so that each result is the
one ``Diagram.run`` gives for that variant, bit for bit.

A run that fails gives its error in its place in the list (a
:class:`~.errors.SimulationError`, its ``.result`` the partial result), as ``Diagram.run``
would have raised it; the other runs are not affected.
"""

from __future__ import annotations

import time as _time
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from .accelerate import _AcceleratedRun, _outputs, _pointer, check_accelerated
from .compile import _Plan
from .errors import SimulationError
from .result import SimulationResult
from .variants import apply_variant

__all__ = ["run_batch_accelerated", "run_batch_normal"]

BatchItem = SimulationResult | SimulationError


def run_batch_normal(run_one, blocks: Mapping[str, Any], variants: Sequence[dict]) -> list:
    """Each variant applied, run by ``run_one()`` (the Python master), and undone."""
    results: list[BatchItem] = []
    for variant in variants:
        undo = apply_variant(blocks, variant)
        try:
            results.append(run_one())
        except SimulationError as exc:
            if exc.result is None:
                raise
            results.append(exc)
        finally:
            apply_variant(blocks, undo)
    return results


def _int_pointer(a: np.ndarray):
    import ctypes

    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_int))


def _call_group(loop, n: int, prepared: list, jobs: int) -> tuple:
    """Run the loop for every prepared run of one structure; (rows, mon, x_end, status, s)."""
    m = len(prepared)
    x0 = np.stack([p.x0 for p in prepared])
    par = np.stack([p.p for p in prepared])
    tab = np.stack([p.tab for p in prepared])
    times = prepared[0].times
    rows, mon, x_end = _outputs(loop, n, m)
    status = np.zeros(m, dtype=np.intc)
    bounds = np.linspace(0, m, min(max(jobs, 1), m) + 1).astype(int)

    def call(lo: int, hi: int) -> None:
        if hi > lo:
            loop.batch(hi - lo, n, _pointer(x0[lo:]), _pointer(par[lo:]), _pointer(times),
                       _pointer(tab[lo:]), _pointer(rows[lo:]), _pointer(mon[lo:]),
                       _pointer(x_end[lo:]), _int_pointer(status[lo:]))  # fmt: skip

    start = _time.perf_counter()
    if len(bounds) > 2:
        with ThreadPoolExecutor(len(bounds) - 1) as pool:
            list(pool.map(call, bounds[:-1], bounds[1:]))
    else:
        call(0, m)
    return rows, mon, x_end, status, (_time.perf_counter() - start) / m


def run_batch_accelerated(
    plan: _Plan,
    blocks: Mapping[str, Any],
    t0: float,
    h: float,
    n: int,
    record: Sequence[str] | None,
    variants: Sequence[dict],
    compile: str = "modular",
    jobs: int = 1,
) -> list[BatchItem]:
    """The runs of ``variants`` in accelerated mode (see the module docstring)."""
    check_accelerated(plan, record, compile)
    items: list[Any] = [None] * len(variants)
    runs: list[tuple[int, _AcceleratedRun, Any]] = []
    for i, variant in enumerate(variants):
        undo = apply_variant(blocks, variant)
        try:
            run = _AcceleratedRun(plan, t0, h, n, record)
            run.inline = compile == "inline"
            runs.append((i, run, run.begin()))
        except SimulationError as exc:
            if exc.result is None:
                raise
            items[i] = exc
        finally:
            apply_variant(blocks, undo)
    groups: dict[tuple, list[tuple[int, _AcceleratedRun, Any]]] = {}
    for item in runs:
        groups.setdefault(item[2].key, []).append(item)
    for group in groups.values():
        loop = group[0][2].loop
        rows, mon, x_end, status, seconds = _call_group(loop, n, [g[2] for g in group], jobs)
        for j, (i, run, prepared) in enumerate(group):
            undo = apply_variant(blocks, variants[i])
            try:
                items[i] = run.end(prepared, rows[j], mon[j], x_end[j], int(status[j]), seconds)
            except SimulationError as exc:
                if exc.result is None:
                    raise
                items[i] = exc
            finally:
                apply_variant(blocks, undo)
    return items
