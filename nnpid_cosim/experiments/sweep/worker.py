"""The worker of every campaign (``reproduce`` and ``sweep``, every engine):
:func:`run_config` runs one :class:`RunConfig` and measures it with the metric registry into
a :class:`RunResult` (never raises); :func:`code_version` identifies the code.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import socket
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nnpid_cosim.constants import STEP
from nnpid_cosim.experiments.sweep.expand import RunConfig
from nnpid_cosim.experiments.sweep.variables import _jsonable
from nnpid_cosim.experiments.tasks import run_rows
from nnpid_cosim.run_status import RunStatus
from nnpid_cosim.traces import trace_array

__all__ = [
    "fault_file",
    "failed_run",
    "measure_run",
    "run_config_in_pool",
    "RunResult",
    "run_config",
    "code_version",
]


@dataclass
class RunResult:
    """What a campaign keeps of one run (the one result type of ``reproduce`` and ``sweep``).

    Attributes
    ----------
    config : RunConfig
        The run.
    status : RunStatus
        ``ok``, ``diverged`` (kept, metrics NaN) or ``failed`` (no metrics); given as a
        RunStatus or its value.
    rows : list of dict
        Four rows (joints 1-4): ``joint``, the metric columns, ``diverged``.
    error : str or None
        What stopped a diverged run, or the failure.
    traceback : str or None
        Traceback of a failure that raised.
    detail : str or None
        JSON error record of a run stopped part-way by a failing block (block, port, time,
        and ``trace``: where its partial trace was written).
    wall_time_s : float
        Wall-clock time of the run (s).
    worker : str
        ``host:pid`` of the process that ran it.
    code_version : str
        :func:`code_version` of the process that ran it.
    trace : ndarray or None
        ``(N, 13)`` in SI units (t s, r and q rad, u V; the columns of
        :data:`nnpid_cosim.traces.TRACE_COLUMNS`), when asked for; the campaign (or the
        worker, ``trace_written``) writes it (in degrees,
        :func:`nnpid_cosim.traces.write_trace`) and drops it.
    mode : str or None
        The mode the run was actually run in (``"normal"`` or ``"accelerated"``: what
        ``"auto"`` resolved to); None when it raised before running (the store then
        writes the configuration's mode).
    trace_written : bool
        The worker wrote the trace itself, where the campaign keeps it, and dropped it.
    """

    config: RunConfig
    status: RunStatus
    rows: list[dict[str, Any]] = field(default_factory=list)
    error: str | None = None
    traceback: str | None = None
    detail: str | None = None
    wall_time_s: float = 0.0
    worker: str = ""
    code_version: str = ""
    trace: np.ndarray | None = None
    mode: str | None = None
    trace_written: bool = False

    def __post_init__(self) -> None:
        self.status = RunStatus.read(self.status)

    @property
    def failed(self) -> bool:
        """True when the run raised or a block failed part-way (no metrics)."""
        return self.status is RunStatus.FAILED

    @property
    def diverged(self) -> bool:
        """True when the run diverged (kept, metrics NaN)."""
        return self.status is RunStatus.DIVERGED


#: One run at a time per process: the compiled plant step keeps its buffers per process.
_RUN_LOCK = threading.Lock()


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


_CODE_VERSION: str | None = None


def code_version() -> str:
    """16 hex digits identifying the code that computes a run's result.

    SHA-256 of the package's sources (``*.py``, ``*.c``, ``*.h`` of ``nnpid_cosim`` and
    its mapped ``plants``, ``analysis``, ``fmus``; build folders excluded) and of the
    versions of Python, numpy, scipy and casadi. Not part of a run's identity (editing a
    comment would otherwise invalidate a sweep) but stored with every row, so that results
    of different code are visible (:func:`write_summary` warns).
    """
    global _CODE_VERSION
    if _CODE_VERSION is None:
        import importlib
        import platform

        digest = hashlib.sha256()
        for name in (
            "nnpid_cosim",
            "nnpid_cosim.plants",
            "nnpid_cosim.analysis",
            "nnpid_cosim.fmus",
        ):
            with contextlib.suppress(ImportError):
                for folder in importlib.import_module(name).__path__:
                    base = Path(folder)
                    files = [
                        f
                        for f in base.rglob("*")
                        if f.suffix in (".py", ".c", ".h")
                        and "build" not in f.relative_to(base).parts[:-1]
                        and "__pycache__" not in f.parts
                    ]
                    for f in sorted(files):
                        digest.update(f"{name}/{f.relative_to(base).as_posix()}\0".encode())
                        digest.update(f.read_bytes())
        versions = [platform.python_version()]
        for module in ("numpy", "scipy", "casadi"):
            with contextlib.suppress(ImportError):
                versions.append(f"{module} {importlib.import_module(module).__version__}")
        digest.update("; ".join(versions).encode())
        _CODE_VERSION = digest.hexdigest()[:16]
    return _CODE_VERSION


def measure_run(config: RunConfig, run: Any, with_trace: bool, wall_time_s: float) -> RunResult:
    """The :class:`RunResult` of ``config`` from its finished
    :class:`~nnpid_cosim.experiments.scenarios.ScenarioRun` ``run`` (never raises).

    Parameters
    ----------
    config : RunConfig
        The run.
    run : ScenarioRun
        What :func:`~nnpid_cosim.experiments.scenarios.run_scenario` (or one item of
        :func:`~nnpid_cosim.experiments.scenario_batch.run_scenario_batch`) returned for it.
    with_trace : bool
        Also keep the sampled trace.
    wall_time_s : float
        Wall-clock time of the run (s), recorded as given.

    Returns
    -------
    RunResult
        ``status="failed"`` when a block failed part-way (no metrics) or measuring raised;
        ``mode`` the mode the run was run in (``"normal"`` or ``"accelerated"``).
    """
    mode = getattr(getattr(run, "signals", None), "mode", None) or config.mode
    common: dict[str, Any] = dict(worker=_worker_name(), code_version=code_version(), mode=mode)
    try:
        trace = trace_array(run) if with_trace else None
        if getattr(run, "failed", False):  # a block failed part-way: no metrics
            record = getattr(run, "error_record", None)
            return RunResult(
                config, RunStatus.FAILED, [], error=run.error,
                detail=None if record is None else json.dumps(_jsonable(record)),
                wall_time_s=wall_time_s, trace=trace, **common,
            )  # fmt: skip
        rows = run_rows(run)
        status = RunStatus.DIVERGED if run.diverged else RunStatus.OK
        return RunResult(config, status, rows, error=run.error, wall_time_s=wall_time_s,
                         trace=trace, **common)  # fmt: skip
    except Exception as exc:  # noqa: BLE001 - a failed run is recorded, the sweep goes on
        return failed_run(config, exc, wall_time_s)


def failed_run(config: RunConfig, exc: BaseException, wall_time_s: float) -> RunResult:
    """The :class:`RunResult` of a run that raised ``exc`` (call it in the ``except``
    block: it records the current traceback)."""
    return RunResult(
        config, RunStatus.FAILED, [], error=f"{type(exc).__name__}: {exc}",
        traceback=traceback.format_exc(), wall_time_s=wall_time_s, worker=_worker_name(),
        code_version=code_version(),
    )  # fmt: skip


def run_config(config: RunConfig, with_trace: bool = False) -> RunResult:
    """Run one configuration and measure it (the worker of every engine; never raises).

    Parameters
    ----------
    config : RunConfig
        The run.
    with_trace : bool
        Also return the sampled trace.

    Returns
    -------
    RunResult
        ``status="failed"`` with the error and traceback when the run raised.
    """
    from nnpid_cosim.experiments.scenarios import run_scenario

    with _RUN_LOCK:
        start = time.perf_counter()
        try:
            run = run_scenario(
                config.scenario_object(),
                config.controller,
                plant=config.plant,
                seed=config.seed,
                t_end=config.t_end,
                step=STEP,
                fmu_path=config.fmu_path,
                controller_options=dict(config.controller_options),
                mode=config.mode,
            )
        except Exception as exc:  # noqa: BLE001 - a failed run is recorded, the sweep goes on
            return failed_run(config, exc, time.perf_counter() - start)
        return measure_run(config, run, with_trace, time.perf_counter() - start)


def fault_file(fault_dir: str | os.PathLike, run_id: str, pid: int) -> Path:
    """Where a pool worker ``pid`` running ``run_id`` records a fatal error of its own."""
    return Path(fault_dir) / f"{run_id}.{pid}.fault"


def run_config_in_pool(config: RunConfig, with_trace: bool, fault_dir: str) -> RunResult:
    """:func:`run_config` in a pool worker that leaves a record if the process dies.

    Before the run the worker opens :func:`fault_file` and points :mod:`faulthandler` at
    it: a fatal signal (SIGSEGV, SIGBUS, SIGABRT, SIGFPE, SIGILL: a crashing FMU or
    library) writes its name and the Python stack there before the process ends. The
    file's name says which process ran which run; the master reads it when the pool
    breaks (:func:`~nnpid_cosim.experiments.sweep.engines.pool_results`). A run that
    returns removes it.
    """
    import faulthandler

    path = fault_file(fault_dir, config.run_id, os.getpid())
    with path.open("w") as handle:
        faulthandler.enable(file=handle, all_threads=False)
        try:
            result = run_config(config, with_trace)
        finally:
            faulthandler.disable()
    path.unlink(missing_ok=True)
    return result
