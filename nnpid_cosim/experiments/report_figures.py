"""The figures of a campaign's report, written one after the other or by worker processes.

Each figure (the three of a scenario, the learning curves, the learned gains) is a
:class:`FigureJob`, a picklable description: the trace files to read (paths, not arrays:
a worker reads its own traces), or the rows and gains to draw, and the output folder.
:func:`write_figures` draws them in this process (``jobs=1``) or in at most ``jobs`` worker
processes of a fork server that has imported matplotlib (POSIX; spawn elsewhere), so the
import is paid once, not per figure.

A failing figure does not lose the others: every job's error is caught and returned as a
:class:`FigureFailure` (the figure's name and the error), the other jobs go on and their
files are listed. A worker that dies (killed, out of memory) breaks the pool; the jobs it
had not finished are drawn again in this process. Workers ignore Ctrl-C: on an interrupt
this process cancels the jobs not started, waits for the running ones (their files are
written atomically: complete or absent) and raises ``KeyboardInterrupt``.
"""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nnpid_cosim.errors import check_choice

__all__ = ["FigureJob", "FigureFailure", "PendingFigures", "draw_job", "start_figures",
           "write_figures"]  # fmt: skip

#: The kinds of :class:`FigureJob`.
_KINDS = ("scenario", "learning", "gains")


@dataclass(frozen=True)
class FigureJob:
    """One figure file set to write (PNG and PDF).

    Attributes
    ----------
    kind : str
        ``"scenario"`` (the angles, errors and drive commands of ``name``, from
        ``trace_files``), ``"learning"`` (the learning curves of task ``name`` from
        ``rows``) or ``"gains"`` (the learned gains of scenario ``name``, ``gains``).
    name : str
        The scenario or task.
    out_dir : str
        The folder the files go to.
    trace_files : mapping
        controller -> trace file (``kind="scenario"``).
    disturbance_time : float, optional
        Instant (s) of the scenario's event, marked in the panels.
    rows : sequence of mappings
        The ``metrics.csv`` rows (``kind="learning"``).
    gains : mapping
        controller -> logged ``t``, ``kp``, ``ki``, ``kd`` (``kind="gains"``).
    gains_run : mapping
        Instead of ``gains``: the keyword arguments of the runs that log them
        (``scenario``, ``controllers``, ``seed``, ``plant``, ``fmu_path``, ``t_end`` in s;
        the learners run again by ``nnpid_cosim.experiments.report``), made by the job itself, so
        that they run beside the other figures. No learner logging gains: no figure.
    """

    kind: str
    name: str
    out_dir: str
    trace_files: Mapping[str, str] = field(default_factory=dict)
    disturbance_time: float | None = None
    rows: Sequence[Mapping[str, Any]] = ()
    gains: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    gains_run: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_choice("figure kind", self.kind, _KINDS)

    @property
    def label(self) -> str:
        """The figure's name in messages: ``<name>`` figures or ``<name>_learning``, ``gains``."""
        return {"scenario": f"{self.name} figures", "learning": f"{self.name}_learning",
                "gains": "gains"}[self.kind]  # fmt: skip


@dataclass(frozen=True)
class FigureFailure:
    """A figure that was not written: ``label`` (:attr:`FigureJob.label`) and the error."""

    label: str
    error: str


def draw_job(job: FigureJob) -> list[Path]:
    """Draw and write the figure(s) of ``job``; returns the files written (PNG and PDF)."""
    from nnpid_cosim.analysis import figures

    out = Path(job.out_dir)
    if job.kind == "scenario":
        from nnpid_cosim.traces import read_trace

        traces = {name: read_trace(path) for name, path in job.trace_files.items()}
        return figures.save_scenario_figures(
            traces, out, scenario=job.name, disturbance_time=job.disturbance_time
        )
    if job.kind == "learning":
        fig = figures.learning_curve_figure(list(job.rows), scenario=job.name)
        return figures.save_figure(fig, out / f"{job.name}_learning")
    gains = job.gains
    if not gains and job.gains_run:
        gains = _gains(**job.gains_run)
    if not gains:
        return []
    fig = figures.gains_figure(gains, scenario=job.name)
    return figures.save_figure(fig, out / "gains")


def _attempt(job: FigureJob) -> list[Path] | FigureFailure:
    """:func:`draw_job`, its error caught (a failed figure must not stop the others)."""
    try:
        return draw_job(job)
    except Exception as exc:  # noqa: BLE001 - any error of one figure is reported, not raised
        return FigureFailure(job.label, f"{type(exc).__name__}: {exc}")


def _worker_start() -> None:
    """In each worker: Ctrl-C is the parent's to handle; import matplotlib once."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import nnpid_cosim.analysis.figures  # noqa: F401 - paid once per worker


def _context() -> Any:
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():  # pragma: no cover
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    with contextlib.suppress(Exception):  # ignored when the fork server already runs
        context.set_forkserver_preload(["nnpid_cosim.analysis.figures"])
    return context


def write_figures(
    jobs: Sequence[FigureJob], *, workers: int = 1
) -> tuple[list[Path], list[FigureFailure]]:
    """Write the figures of ``jobs``; returns (the files written, the figures that failed).

    Parameters
    ----------
    jobs : sequence of FigureJob
        The figures, in the order their files are listed.
    workers : int
        At most this many worker processes (>= 1); ``1`` draws in this process.

    Returns
    -------
    files : list of Path
        Every file written, in the order of ``jobs``.
    failures : list of FigureFailure
        The figures not written, each with its error.
    """
    return start_figures(jobs, workers=workers).collect()


def start_figures(jobs: Sequence[FigureJob], *, workers: int = 1) -> PendingFigures:
    """Start drawing the figures of ``jobs`` on worker processes and return at once; the
    caller goes on with other work and then calls :meth:`PendingFigures.collect` (or
    :meth:`PendingFigures.cancel`). With ``workers=1`` nothing starts: ``collect`` draws
    them in this process. Parameters as :func:`write_figures`."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    return PendingFigures(list(jobs), min(workers, len(jobs), os.cpu_count() or 1))


class PendingFigures:
    """Figures being drawn by worker processes (:func:`start_figures`) while this process
    does something else (``reproduce`` compares the settings' pairs meanwhile)."""

    def __init__(self, jobs: list[FigureJob], n_workers: int):
        self.jobs = jobs
        self._pool: ProcessPoolExecutor | None = None
        self._futures: dict[int, Future] = {}
        if n_workers > 1:
            self._pool = ProcessPoolExecutor(
                n_workers, mp_context=_context(), initializer=_worker_start
            )
            # the gains first: their runs are the longest job
            order = sorted(range(len(jobs)), key=lambda i: jobs[i].kind != "gains")
            self._futures = {i: self._pool.submit(_attempt, jobs[i]) for i in order}

    def cancel(self) -> None:
        """Cancel the figures not started; the running ones finish whole (their files are
        written atomically)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)

    def collect(self) -> tuple[list[Path], list[FigureFailure]]:
        """Wait for the figures (drawing here those of a dead worker, or all of them without
        workers) and return (the files written, the figures that failed), as
        :func:`write_figures`."""
        results: list[list[Path] | FigureFailure | None] = [None] * len(self.jobs)
        if self._pool is None:
            results = [_attempt(job) for job in self.jobs]
        else:
            try:
                for index, future in self._futures.items():
                    with contextlib.suppress(BrokenProcessPool):
                        results[index] = future.result()
            except KeyboardInterrupt:
                self.cancel()
                raise
            finally:
                self._pool.shutdown(wait=True)
        files: list[Path] = []
        failures: list[FigureFailure] = []
        for job, result in zip(self.jobs, results, strict=True):
            if result is None:  # its worker died: draw it here
                result = _attempt(job)
            if isinstance(result, FigureFailure):
                failures.append(result)
            else:
                files += result
        return files, failures


def _gains(scenario: str, controllers: Sequence[str], seed: int, plant: str,
           fmu_path: str | None, t_end: float) -> dict[str, dict[str, np.ndarray]]:  # fmt: skip
    """Run the learners once more with their gains logged (``record=["controller.kp", ...]``)."""
    from nnpid_cosim.constants import STEP
    from nnpid_cosim.diagram import SimulationError
    from nnpid_cosim.diagram.logging import log_interface
    from nnpid_cosim.experiments.scenarios import build_diagram

    out = {}
    for name in controllers:
        d = build_diagram(scenario, name, plant=plant, seed=seed, step=STEP, fmu_path=fmu_path)
        logged = log_interface(d.blocks["controller"])
        if logged is None or not all(k in logged[0] for k in ("kp", "ki", "kd")):
            continue
        record = [f"controller.{k}" for k in ("kp", "ki", "kd")]
        try:
            result = d.run(t_end, record=record)
        except SimulationError as exc:  # a diverged learner: plot up to where it stopped
            if exc.result is None:
                continue
            result = exc.result
        out[name] = {"t": np.asarray(result.time)}
        out[name].update({k: np.asarray(result[f"controller.{k}"]) for k in ("kp", "ki", "kd")})
    return out
