"""Running the studio's diagram with progress: the master of :meth:`Diagram.run`, watched.

A run is started from the document the page sends, loaded by the diagram-file loader
(:func:`~.document.check_document`): the blocks are built afresh for every run, so a run is
the run of the saved file (``simulate`` of it gives the same numbers, bit for bit). In
``"normal"`` mode the run loop of the Python master executes in a worker thread while
:meth:`StudioRun.progress` reads how many samples are complete (the master fills its record
row by row) and hands the new rows to the page, so that the scopes move while it runs. In
``"accelerated"`` mode the diagram is compiled to one C loop and run in one call: progress
says ``compiling`` then ``running``, and the samples come at the end.

A run that fails keeps its partial result (the samples before the failure), with the block,
port and time of the error. :meth:`StudioRun.cancel` stops a normal run after the current
step (a watch on a stepping block, as :meth:`Diagram.watch` offers): the page closing its
connection or Ctrl-C end the run, with the samples so far.
"""

from __future__ import annotations

import math
import threading
import time as _time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..diagram import DiagramError, SimulationError, SimulationResult
from ..diagram.run import _Run
from ..errors import check_run_mode
from ..files.diagram_file import DiagramFile

__all__ = ["CANCELLED", "StudioRun", "failure_data", "result_data"]

#: the message of a run stopped from the studio (page closed, Ctrl-C, stop)
CANCELLED = "stopped from the studio"


def _finite_list(values: np.ndarray) -> list[float | None]:
    """The floats of ``values``, NaN and Inf as None (JSON has neither)."""
    return [v if math.isfinite(v) else None for v in values.tolist()]


def result_data(result: SimulationResult) -> dict[str, Any]:
    """A :class:`SimulationResult` as JSON-ready data.

    Returns
    -------
    dict
        ``{"time": [s], "complete": bool, "signals": [{"name", "unit", "width",
        "values": [[element 1 over time], ...]}]}``; values in the signals' SI units.
    """
    signals = []
    for name in result.signals:
        data = np.asarray(result[name], dtype=float).reshape(len(result.time), -1)
        signals.append(
            {
                "name": name,
                "unit": result.units.get(name, "1"),
                "width": data.shape[1],
                "values": [_finite_list(data[:, i]) for i in range(data.shape[1])],
            }
        )
    return {
        "time": _finite_list(np.asarray(result.time, dtype=float)),
        "complete": bool(result.complete),
        "signals": signals,
    }


def _check_record(plan: Any, record: Sequence[str] | None) -> None:
    """Refuse unknown recorded signals with :meth:`Diagram.run`'s message."""
    unknown = [r for r in record or () if r not in plan.columns and r not in plan.log_ports]
    if unknown:
        logged = f"; logged signals: {', '.join(plan.log_ports)}" if plan.log_ports else ""
        raise DiagramError(
            [f"record: no output port or logged signal {r!r}; output ports: "
             + ", ".join(plan.columns) + logged for r in unknown]
        )  # fmt: skip


class StudioRun:
    """One run of a loaded diagram file, watched from another thread.

    Parameters
    ----------
    loaded : DiagramFile
        The diagram file, loaded for this run (its blocks are used once).
    mode : {"normal", "accelerated"}
        The run mode (see :meth:`Diagram.run`).
    """

    def __init__(self, loaded: DiagramFile, mode: str) -> None:
        check_run_mode(mode)
        self.loaded = loaded
        self.mode = mode
        self.phase = "starting"
        self._cancel = threading.Event()
        self._run: _Run | None = None
        self._sent = 0
        self.wall_time = 0.0

    def cancel(self) -> None:
        """Stop a normal run after its current step (its samples so far are kept)."""
        self._cancel.set()

    def _cancel_check(self, block: Any) -> str | None:
        return CANCELLED if self._cancel.is_set() else None

    def execute(self) -> SimulationResult:
        """Run to the file's ``t_end`` (call in a worker thread).

        Raises
        ------
        DiagramError
            The diagram is refused (nothing ran).
        SimulationError
            A block failed, or the run was cancelled (``.result``: the partial result).
        """
        start = _time.perf_counter()
        diagram, record = self.loaded.diagram, self.loaded.record
        t_end = self.loaded.t_end
        try:
            plan = diagram._compile(t_end)
            _check_record(plan, record)
            n = round((float(t_end) - diagram.t0) / diagram.step)
            if self.mode == "accelerated":
                from ..diagram.accelerate import run_accelerated

                self.phase = "compiling"
                return run_accelerated(plan, diagram.t0, diagram.step, n, record)
            stepping = [e.name for e in plan.entries if e.steps and "." not in e.name]
            if stepping:
                diagram.watch(stepping[0], self._cancel_check)
                plan = diagram._compile(t_end)
            self._run = _Run(plan, diagram.t0, diagram.step, n, record)
            self.phase = "running"
            return self._run.execute()
        finally:
            self.wall_time = _time.perf_counter() - start

    def progress(self) -> dict[str, Any]:
        """What is done: ``{"type": "progress", "phase", "rows", "total", "t"}`` and, in
        normal mode, the rows completed since the last call (``"chunk"``: ``{"start",
        "time", "signals": {name: [[element over the new rows], ...]}}``, the recorded
        output ports only)."""
        message: dict[str, Any] = {"type": "progress", "phase": self.phase}
        run = self._run
        if run is None:
            return message
        rows = run.rows_done
        message.update(rows=rows, total=run.n + 1, t=run.t0 + max(rows - 1, 0) * run.h)
        if rows > self._sent:
            names = run.record if run.record is not None else list(run.plan.columns)
            signals = {}
            for name in names:
                if name in run.plan.columns:
                    lo, hi = run.plan.columns[name]
                    block = run.data[self._sent : rows, lo:hi]
                    signals[name] = [_finite_list(block[:, i]) for i in range(hi - lo)]
            times = run.t0 + np.arange(self._sent, rows) * run.h
            message["chunk"] = {"start": self._sent, "time": _finite_list(times),
                                "signals": signals}  # fmt: skip
            self._sent = rows
        return message


def failure_data(exc: BaseException) -> dict[str, Any]:
    """A failed run as the page shows it: the message, on its block, with the partial
    result when the master kept one."""
    if isinstance(exc, SimulationError):
        data = exc.to_dict()
        data["cancelled"] = CANCELLED in str(exc)
        data["result"] = None if exc.result is None else result_data(exc.result)
        return {"type": "failed", **data}
    if isinstance(exc, DiagramError):
        return {"type": "failed", "error": type(exc).__name__, "message": str(exc),
                "problems": list(exc.problems), "result": None}  # fmt: skip
    return {"type": "failed", "error": type(exc).__name__, "message": f"{type(exc).__name__}: "
            f"{exc}", "result": None}  # fmt: skip
