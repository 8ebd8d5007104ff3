"""Campaigns of closed-loop runs: scenarios x controllers x seeds, with nothing lost.

:func:`run_campaign` runs every combination (in a process pool), and for each finished run

- writes its trace ``<out>/traces/<scenario>_<controller>_seed<k>.csv`` (atomically),
- appends its four per-joint rows to ``<out>/metrics.csv`` (flushed at once),

so an interrupted campaign keeps every finished run, and ``resume=True`` skips them. A run
whose controller diverges is kept and marked ``diverged``; a run that fails is recorded in
``<out>/failures.json`` with its error (for a run that failed part-way, also the block, the
time and the partial trace it left), and the others carry on. On Ctrl-C (SIGINT) the queued
runs are cancelled and the ones already running are finished and written (the workers
ignore SIGINT); a second Ctrl-C abandons them.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from .analysis.metrics import step_metrics_deg
from .analysis.tables import COLUMNS

__all__ = [
    "RunSpec",
    "RunOutcome",
    "CampaignResult",
    "InterruptGuard",
    "ignore_sigint",
    "metrics_rows",
    "run_campaign",
    "run_one",
    "trace_path",
]


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign.

    Parameters
    ----------
    scenario, controller : str
        Registry names.
    seed : int
        Seed of the controller's initial weights and of the measurement noise.
    plant : {"analytical", "fmu"}
        Which plant.
    t_end : float
        Duration (s).
    fmu_path : str or None
        The FMU for ``plant="fmu"``.
    scenario_overrides : tuple of (name, value) pairs
        Fields of the :class:`~nnpid_cosim.scenarios.Scenario` to change (e.g.
        ``(("payload", 1.0),)``); hashable so that a spec can be a key.
    controller_options : tuple of (name, value) pairs
        Overrides of the registered controller's settings.
    """

    scenario: str
    controller: str
    seed: int
    plant: str = "analytical"
    t_end: float = 5.0
    fmu_path: str | None = None
    scenario_overrides: tuple[tuple[str, Any], ...] = ()
    controller_options: tuple[tuple[str, Any], ...] = ()

    @property
    def key(self) -> tuple[str, str, str, int]:
        return (self.scenario, self.controller, self.plant, int(self.seed))

    def label(self) -> str:
        return f"{self.scenario}/{self.controller} seed {self.seed}"


@dataclass
class RunOutcome:
    """What a finished run hands back to the campaign (rows, timing, failure)."""

    spec: RunSpec
    rows: list[dict[str, Any]] = field(default_factory=list)
    wall_time: float = 0.0
    diverged: bool = False
    error: str | None = None
    failure: str | None = None  # traceback of an outright failure
    detail: dict[str, Any] | None = None  # error record of a run that failed part-way


@dataclass
class CampaignResult:
    """Summary of a campaign: outcomes of the runs done now, the ones skipped on resume."""

    outcomes: list[RunOutcome]
    skipped: list[RunSpec]
    interrupted: bool = False

    @property
    def failures(self) -> list[RunOutcome]:
        return [o for o in self.outcomes if o.failure is not None]

    @property
    def diverged(self) -> list[RunOutcome]:
        return [o for o in self.outcomes if o.diverged]


def trace_path(out_dir: Path, spec: RunSpec) -> Path:
    """``<out>/traces/<scenario>_<controller>_seed<k>.csv``."""
    return Path(out_dir) / "traces" / f"{spec.scenario}_{spec.controller}_seed{spec.seed}.csv"


def _finite_or_nan(value: float) -> float:
    return float(value) if value is not None and math.isfinite(value) else float("nan")


def metrics_rows(run: Any, spec: RunSpec) -> list[dict[str, Any]]:
    """The four per-joint rows of ``metrics.csv`` for a :class:`ScenarioRun`.

    Metrics follow :func:`nnpid_cosim.analysis.metrics.step_metrics` (degrees, seconds,
    percent, volts). A diverged run's metrics are NaN: a partial trace has no steady state.
    """
    rows = []
    q0 = run.q[0] if len(run.q) else np.full(4, np.nan)
    for j in range(4):
        row: dict[str, Any] = {
            "scenario": spec.scenario,
            "controller": spec.controller,
            "plant": spec.plant,
            "joint": j + 1,
            "seed": int(spec.seed),
        }
        values = dict.fromkeys(
            ("e_ss_deg", "peak_time_s", "settling_time_s", "overshoot_pct", "rise_time_s",
             "iae_deg_s", "max_abs_u_V", "saturated_frac"), float("nan"),
        )  # fmt: skip
        if not run.diverged and len(run.time) >= 2:
            m = step_metrics_deg(run.time, run.q[:, j], float(run.r[-1, j]), y0_rad=float(q0[j]),
                                 u=run.u[:, j])  # fmt: skip
            values.update(
                e_ss_deg=m.e_ss, peak_time_s=m.peak_time, settling_time_s=m.settling_time,
                overshoot_pct=m.overshoot_pct, rise_time_s=m.rise_time, iae_deg_s=m.iae,
                max_abs_u_V=m.max_abs_u, saturated_frac=m.saturated_frac,
            )  # fmt: skip
        row.update({k: _finite_or_nan(v) for k, v in values.items()})
        row["diverged"] = bool(run.diverged)
        rows.append(row)
    return rows


def run_one(spec: RunSpec, out_dir: str | os.PathLike) -> RunOutcome:
    """Run one spec, write its trace, return its metrics rows (never raises)."""
    from .scenarios import run_scenario, with_overrides

    start = time.perf_counter()
    try:
        scenario = (
            with_overrides(spec.scenario, **dict(spec.scenario_overrides))
            if spec.scenario_overrides else spec.scenario
        )  # fmt: skip
        run = run_scenario(
            scenario, spec.controller, plant=spec.plant, seed=spec.seed, t_end=spec.t_end,
            fmu_path=spec.fmu_path, controller_options=dict(spec.controller_options),
        )  # fmt: skip
        path = trace_path(Path(out_dir), spec)
        tmp = path.with_suffix(".csv.part")
        run.to_csv(tmp)
        os.replace(tmp, path)
        if getattr(run, "failed", False):  # failed part-way: the trace is kept, no metrics
            detail = dict(run.error_record or {}, trace=str(path))
            return RunOutcome(spec, [], time.perf_counter() - start, error=run.error,
                              failure=run.error, detail=detail)  # fmt: skip
        rows = metrics_rows(run, spec)
        return RunOutcome(
            spec, rows, time.perf_counter() - start, diverged=run.diverged, error=run.error
        )
    except Exception as exc:  # noqa: BLE001 - a failed run is recorded, the campaign goes on
        return RunOutcome(
            spec, [], time.perf_counter() - start, error=f"{type(exc).__name__}: {exc}",
            failure=traceback.format_exc(),
        )  # fmt: skip


def _done_keys(metrics_csv: Path, out_dir: Path) -> set[tuple[str, str, str, int]]:
    """Runs with all four rows in metrics.csv and a trace on disk."""
    if not metrics_csv.exists():
        return set()
    counts: dict[tuple[str, str, str, int], int] = {}
    with metrics_csv.open(newline="") as handle:
        for row in csv.DictReader(handle):
            try:
                key = (row["scenario"], row["controller"], row["plant"], int(row["seed"]))
            except (KeyError, ValueError, TypeError):
                continue
            counts[key] = counts.get(key, 0) + 1
    done = set()
    for key, count in counts.items():
        spec = RunSpec(key[0], key[1], key[3], plant=key[2])
        if count >= 4 and trace_path(out_dir, spec).exists():
            done.add(key)
    return done


class _MetricsWriter:
    """Appends rows to metrics.csv, writing the header once, flushing after every run."""

    def __init__(self, path: Path, keep: set[tuple[str, str, str, int]]) -> None:
        self.path = path
        # keep only the complete runs of an earlier campaign (drop partial leftovers)
        kept_rows = []
        if path.exists():
            with path.open(newline="") as handle:
                for row in csv.DictReader(handle):
                    try:
                        key = (row["scenario"], row["controller"], row["plant"], int(row["seed"]))
                    except (KeyError, ValueError, TypeError):
                        continue
                    if key in keep:
                        kept_rows.append(row)
        self.handle = path.open("w", newline="")
        self.writer = csv.DictWriter(self.handle, fieldnames=list(COLUMNS))
        self.writer.writeheader()
        for row in kept_rows:
            self.writer.writerow({k: row[k] for k in COLUMNS})
        self.handle.flush()

    def write(self, rows: Iterable[dict[str, Any]]) -> None:
        for row in rows:
            out = {k: row[k] for k in COLUMNS}
            for k, v in out.items():
                if isinstance(v, float):
                    out[k] = "nan" if math.isnan(v) else f"{v:.6g}"
            self.writer.writerow(out)
        self.handle.flush()
        os.fsync(self.handle.fileno())

    def close(self) -> None:
        self.handle.close()


class _Progress:
    """One status line on a terminal, one line per finished run otherwise."""

    def __init__(self, total: int, stream: Any = None) -> None:
        self.total = total
        self.done = 0
        self.start = time.perf_counter()
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def update(self, outcome: RunOutcome) -> None:
        self.done += 1
        elapsed = time.perf_counter() - self.start
        eta = elapsed / self.done * (self.total - self.done)
        status = "FAILED" if outcome.failure else ("diverged" if outcome.diverged else "ok")
        text = (
            f"[{self.done:>4}/{self.total}] {100 * self.done / self.total:5.1f}%  "
            f"{outcome.spec.label():<40} {outcome.wall_time:5.1f} s {status:<8} "
            f"elapsed {elapsed:6.0f} s, left ~{eta:5.0f} s"
        )
        if self.tty:
            self.stream.write("\r" + text[:120].ljust(120))
            if self.done == self.total:
                self.stream.write("\n")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()


def run_campaign(
    specs: Sequence[RunSpec],
    out_dir: str | os.PathLike,
    *,
    jobs: int = 1,
    resume: bool = False,
    progress: bool = True,
    on_outcome: Callable[[RunOutcome], None] | None = None,
) -> CampaignResult:
    """Run every spec, writing traces and ``metrics.csv`` into ``out_dir`` as runs finish.

    Parameters
    ----------
    specs : sequence of RunSpec
        The runs.
    out_dir : path-like
        Output folder (created).
    jobs : int
        Worker processes (>= 1); 1 runs in this process.
    resume : bool
        Skip runs already complete in ``out_dir`` (rows in metrics.csv and a trace);
        without it an existing metrics.csv is replaced.
    progress : bool
        Show progress on stderr.
    on_outcome : callable, optional
        Called with every :class:`RunOutcome` as it arrives.

    Returns
    -------
    CampaignResult
        Also when interrupted (Ctrl-C): ``interrupted`` is then True and the finished runs
        are on disk.
    """
    if not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    out = Path(out_dir)
    (out / "traces").mkdir(parents=True, exist_ok=True)
    metrics_csv = out / "metrics.csv"
    done = _done_keys(metrics_csv, out) if resume else set()
    todo = [s for s in specs if s.key not in done]
    skipped = [s for s in specs if s.key in done]
    writer = _MetricsWriter(metrics_csv, done)
    meter = _Progress(len(todo)) if progress and todo else None
    outcomes: list[RunOutcome] = []

    def accept(outcome: RunOutcome) -> None:
        writer.write(outcome.rows)
        outcomes.append(outcome)
        if meter:
            meter.update(outcome)
        if on_outcome:
            on_outcome(outcome)

    with InterruptGuard() as stop:
        try:
            if jobs == 1 or len(todo) <= 1:
                for spec in todo:
                    if stop.requested:
                        break
                    accept(run_one(spec, out))
            else:
                _run_pool(todo, out, jobs, accept, stop)
        except KeyboardInterrupt:  # a second Ctrl-C: the runs in progress are abandoned
            stop.requested = True
        finally:
            writer.close()
    if stop.requested:
        finished = {o.spec.key for o in outcomes}
        for spec in todo:  # abandoned runs may have left a half-written trace
            if spec.key not in finished:
                trace_path(out, spec).with_suffix(".csv.part").unlink(missing_ok=True)
    _write_failures(out, outcomes)
    return CampaignResult(outcomes, skipped, stop.requested)


class InterruptGuard:
    """Ctrl-C (SIGINT) during a campaign: the first one stops starting new runs and lets the
    runs in progress finish (they are written); a second one raises KeyboardInterrupt.

    Installed only in the main thread and only where SIGINT has Python's default handler.
    Used as a context manager; ``requested`` says whether Ctrl-C came.

    Parameters
    ----------
    stream : file-like, optional
        Where the notice goes (default stderr).
    """

    def __init__(self, stream: Any = None) -> None:
        self.requested = False
        self.stream = stream
        self._previous: Any = None

    def __enter__(self) -> InterruptGuard:
        if (
            threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler
        ):
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print("\ninterrupted: finishing the run(s) in progress, then stopping "
              "(Ctrl-C again to abandon them)", file=self.stream or sys.stderr,
              flush=True)  # fmt: skip

    def __exit__(self, *exc: Any) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def ignore_sigint() -> None:
    """Worker initializer: Ctrl-C is for the parent, which lets running runs finish."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_pool(
    todo: Sequence[RunSpec],
    out: Path,
    jobs: int,
    accept: Callable[[RunOutcome], None],
    stop: InterruptGuard,
) -> None:
    """Run ``todo`` in ``jobs`` worker processes, at most ``jobs`` submitted at a time (so
    every submitted run is running: after Ctrl-C those finish and no other starts)."""
    with ProcessPoolExecutor(
        max_workers=jobs, mp_context=get_context("spawn"), initializer=ignore_sigint
    ) as pool:
        queue = iter(todo)
        pending: set[Future] = set()
        try:
            while True:
                if not stop.requested:
                    for spec in queue:
                        pending.add(pool.submit(run_one, spec, str(out)))
                        if len(pending) >= jobs:
                            break
                if not pending:
                    break
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    accept(future.result())
        except KeyboardInterrupt:
            for process in list((getattr(pool, "_processes", None) or {}).values()):
                process.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _write_failures(out: Path, outcomes: Sequence[RunOutcome]) -> None:
    failed = [
        {"scenario": o.spec.scenario, "controller": o.spec.controller, "plant": o.spec.plant,
         "seed": o.spec.seed, "error": o.error, "traceback": o.failure,
         **({"detail": o.detail} if o.detail else {})}
        for o in outcomes if o.failure is not None
    ]  # fmt: skip
    path = out / "failures.json"
    if failed:
        path.write_text(json.dumps(failed, indent=2))
    elif path.exists():
        path.unlink()
