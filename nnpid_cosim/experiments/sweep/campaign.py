"""The one run pipeline: :func:`run_campaign` runs a list of :class:`RunConfig` (from
``reproduce`` or from a sweep spec) on an engine, shows one progress meter, writes one kind
of trace, keeps every finished run in one store and resumes from it; :func:`run_sweep` is
its sweep preset (summary, ``sweep.json``), ``nnpid-cosim reproduce`` another
(:mod:`nnpid_cosim.experiments.reproduction`).

A folder of a campaign::

    DIR/results/part-*.parquet   4 rows (joints) per finished run, written atomically
    DIR/failures/part-*.parquet  one row per failed attempt
    DIR/traces/*.csv             traces (:mod:`nnpid_cosim.traces`), when asked for
    DIR/metrics.csv              with ``csv_views``: the finished runs' rows (the columns of
                                 :data:`nnpid_cosim.analysis.tables.COLUMNS`), appended and
                                 fsynced as each run finishes
    DIR/failures.json            with ``csv_views``: this session's failed runs

A run is done when its rows are in the store and, when traces are written, its trace is on
disk; ``resume=True`` runs the others (a run that failed before is tried again).
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from nnpid_cosim.analysis.atomic import atomic_write_text
from nnpid_cosim.errors import check_choice
from nnpid_cosim.experiments import fork_server
from nnpid_cosim.experiments.sweep.batches import BATCH_SIZE, plan_units
from nnpid_cosim.experiments.sweep.csv_views import CsvViews
from nnpid_cosim.experiments.sweep.engines import (
    WorkerPool,
    dask_results,
    engine_name,
    pool_results,
    serial_results,
)
from nnpid_cosim.experiments.sweep.expand import RunConfig, expand
from nnpid_cosim.experiments.sweep.interrupt import InterruptGuard
from nnpid_cosim.experiments.sweep.progress import Progress
from nnpid_cosim.experiments.sweep.store import ResultStore, _store_for, warm_pyarrow
from nnpid_cosim.experiments.sweep.summary import write_summary
from nnpid_cosim.experiments.sweep.trace_names import TRACE_NAMES, trace_path
from nnpid_cosim.experiments.sweep.variables import SweepError, SweepSpec
from nnpid_cosim.experiments.sweep.worker import RunResult, code_version
from nnpid_cosim.run_status import RunStatus
from nnpid_cosim.traces import write_trace

__all__ = [
    "TRACE_NAMES",
    "SweepResult",
    "folder_lock",
    "run_campaign",
    "run_sweep",
    "trace_path",
]


@dataclass
class SweepResult:
    """What a session of a campaign (:func:`run_campaign`, :func:`run_sweep`) did.

    Attributes
    ----------
    configs : list of RunConfig
        Every run of the campaign.
    skipped : int
        Runs already done (resume).
    results : list of RunResult
        Runs finished in this session (without traces).
    lost : list of RunConfig
        Runs the cluster lost (not recorded; run them with ``resume=True``).
    interrupted : bool
        Stopped by Ctrl-C (finished runs are stored).
    wall_time_s : float
        Duration of the session (s).
    engine : str
        What ran the runs.
    files : dict
        Summary files written: name -> path.
    batch_size : int
        The most runs of one structure a worker ran as one batch (1: each on its own).
    """

    configs: list[RunConfig]
    skipped: int
    results: list[RunResult]
    lost: list[RunConfig]
    interrupted: bool
    wall_time_s: float
    engine: str
    files: dict[str, Path] = field(default_factory=dict)
    batch_size: int = 1

    @property
    def failures(self) -> list[RunResult]:
        return [r for r in self.results if r.status == "failed"]

    @property
    def diverged(self) -> list[RunResult]:
        return [r for r in self.results if r.status == "diverged"]

    @property
    def complete(self) -> bool:
        """Every run of the campaign is done."""
        ok = sum(r.status != "failed" for r in self.results)
        return self.skipped + ok == len(self.configs)


@contextlib.contextmanager
def folder_lock(root: Path) -> Iterator[None]:
    """One campaign session per folder at a time (:func:`~nnpid_cosim.experiments.lockfile.
    held` on ``DIR/.sweep.lock``: re-entrant in one process, so ``reproduce`` holds it from
    its first run to its last output; SweepError naming the process that holds it)."""
    from nnpid_cosim.experiments.lockfile import LockHeldError, held

    try:
        with held(Path(root) / ".sweep.lock", f"{root} (a campaign folder)"):
            yield
    except LockHeldError as exc:
        raise SweepError(f"{exc} (another sweep or reproduce session)") from None


_folder_lock = folder_lock


def run_campaign(
    configs: Sequence[RunConfig],
    out_dir: str | os.PathLike,
    *,
    jobs: int | None = None,
    scheduler: Any = None,
    resume: bool = False,
    replace: bool = False,
    progress: bool = True,
    stream: Any = None,
    on_result: Callable[[RunResult], None] | None = None,
    flush_seconds: float = 5.0,
    traces: str | None = "named",
    csv_views: bool = True,
    store: ResultStore | None = None,
    prepare: Callable[[], None] | None = None,
    finish: Callable[[SweepResult], None] | None = None,
    batch_size: int = BATCH_SIZE,
    pool: WorkerPool | None = None,
) -> SweepResult:
    """Run every configuration not done yet in ``out_dir``; keep every finished run.

    Parameters
    ----------
    configs : sequence of RunConfig
        The runs (:func:`~nnpid_cosim.experiments.sweep.make_config`,
        :func:`~nnpid_cosim.experiments.sweep.expand`).
    out_dir : path-like
        The campaign folder (created; see the module docstring).
    jobs : int, optional
        Local worker processes (default: all cores); 1 runs in this process. The workers
        start from a fork server on POSIX, so a script that calls this with ``jobs > 1``
        needs the ``if __name__ == "__main__":`` guard.
    scheduler : str or distributed.Client, optional
        A Dask scheduler address (``"tcp://host:8786"``) or client: run there instead.
    resume : bool
        Continue the campaign in ``out_dir``: run only the runs not done.
    replace : bool
        Without ``resume``: delete the results of an earlier campaign in ``out_dir`` first
        (``reproduce``); when False such a folder is an error (``sweep``).
    progress : bool
        Show progress on ``stream`` (default stderr).
    stream : file-like, optional
        Where the progress and notices go.
    on_result : callable, optional
        Called with each :class:`RunResult` as it is accepted.
    flush_seconds : float
        Finished runs are written to the store at least this often (s).
    traces : {"named", "run_id"} or None
        Write every run's trace, named as :func:`trace_path` says; None: no traces.
    csv_views : bool
        Also write ``metrics.csv`` and ``failures.json``.
    store : ResultStore, optional
        The store (default: one without swept-setting columns).
    prepare : callable, optional
        Called under the folder lock once the folder is checked, before any run.
    finish : callable, optional
        Called under the folder lock with the :class:`SweepResult` at the end.
    batch_size : int
        The most consecutive runs of one structure (configurations that differ only in
        the seed) that a local worker runs as one batch
        (:mod:`~nnpid_cosim.experiments.sweep.batches`; the same results bit for bit);
        1 runs every run on its own. The Dask engine runs one run per task.
    pool : WorkerPool, optional
        Local workers shared with other campaigns (``reproduce``'s); default a pool of this
        campaign's own, of ``jobs`` processes, ended with it.

    Returns
    -------
    SweepResult
        Also after Ctrl-C (``interrupted``): the finished runs are stored.

    Raises
    ------
    SweepError
        The folder holds results and neither ``resume`` nor ``replace`` is set, the folder
        is in use, or the cluster cannot be reached.
    """
    if jobs is None:
        jobs = os.cpu_count() or 1
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    plan_units([], batch_size)  # refuses a bad batch_size before anything is touched
    if traces is not None:
        check_choice("trace naming", traces, TRACE_NAMES)
    notices = stream or sys.stderr
    started = time.perf_counter()
    _start_early(jobs, scheduler)
    root = Path(out_dir)
    root.mkdir(parents=True, exist_ok=True)
    configs = list(configs)
    engine = engine_name(jobs, scheduler)
    with folder_lock(root):
        store = store or ResultStore(root)
        if store.has_data() and not resume:
            if not replace:
                raise SweepError(
                    f"{root} holds the results of a sweep; resume it (--resume) or "
                    "choose another folder"
                )
            store.clear()
        for bad in store.recover():
            print(f"sweep: {bad.with_suffix('')} was unreadable; set aside as {bad.name}, its "
                  "runs are run again", file=notices)  # fmt: skip
        if traces is not None:
            for leftover in (root / "traces").glob("*.tmp"):
                leftover.unlink()
        if prepare:
            prepare()
        done = store.done_ids()
        if traces is not None:
            done = {
                c.run_id
                for c in configs
                if c.run_id in done and trace_path(root, c, traces).exists()
            }
        # the code version hashes the sources: only when there are stored runs to compare
        other = store.code_versions() - {code_version()} if done else set()
        if done and other:
            print(
                f"sweep: warning: {root} holds runs computed by other code "
                f"({', '.join(sorted(other))}; now {code_version()}); the new runs may not "
                "match them bit for bit",
                file=notices,
            )
        stored_modes = store.modes() if done else set()
        expected = {m for c in configs for m in _modes_of(c)}
        mixed = stored_modes - expected
        if mixed:
            session = sorted({_modes_of(c)[-1] for c in configs})
            print(
                f"sweep: note: {root} holds runs computed in {' and '.join(sorted(mixed))} "
                f"mode; this session runs {' and '.join(session)} "
                "mode. They are not run again: the modes give the same results bit for bit "
                "on the arm's loops (each run's mode is in the store's `mode` column)",
                file=notices,
            )
        todo = [c for c in configs if c.run_id not in done]
        skipped = len(configs) - len(todo)
        views = None
        if csv_views:
            kept = store.rows_of([c.run_id for c in configs if c.run_id in done])
            views = CsvViews(root, kept, {c.run_id: i for i, c in enumerate(configs)})
        meter = Progress(len(todo), stream) if progress and todo else None
        results: list[RunResult] = []
        lost: list[RunConfig] = []
        last_flush = time.perf_counter()
        with_trace = traces is not None
        stop = InterruptGuard(stream).__enter__()
        if not todo:
            source: Iterator[RunResult] = iter(())
        elif scheduler is not None:
            source = dask_results(todo, scheduler, with_trace, lost, stop)
        else:
            units = plan_units(todo, batch_size, jobs)
            trace_to = None if traces is None else (str(root), traces)  # the workers write them
            if jobs == 1 or len(units) == 1:
                source = serial_results(units, with_trace, stop, trace_to)
            else:
                source = pool_results(
                    units, min(jobs, len(units)), with_trace, stop, trace_to=trace_to,
                    shared=pool,
                )  # fmt: skip
        try:
            for result in source:
                if result.trace is not None and traces is not None:
                    path = write_trace(trace_path(root, result.config, traces), result.trace)
                    if result.detail:
                        detail = {**json.loads(result.detail), "trace": str(path)}
                        result.detail = json.dumps(detail)
                result.trace = None
                store.add(result)
                if views:
                    views.add(result)
                results.append(result)
                if meter:
                    meter.update(result)
                if time.perf_counter() - last_flush >= flush_seconds:
                    store.flush()
                    last_flush = time.perf_counter()
                if on_result:
                    on_result(result)
        except KeyboardInterrupt:  # a second Ctrl-C: the runs in progress are abandoned
            stop.requested = True
        finally:
            stop.__exit__()
            with contextlib.suppress(Exception):
                close = getattr(source, "close", None)
                if close:
                    close()
            try:
                store.flush()
            finally:
                if views:
                    views.close(results)
                if meter:
                    meter.close()
        outcome = SweepResult(
            configs, skipped, results, lost, stop.requested, time.perf_counter() - started,
            engine, batch_size=1 if scheduler is not None else batch_size,
        )  # fmt: skip
        if finish:
            finish(outcome)
    return outcome


def _start_early(jobs: int, scheduler: Any) -> None:
    """With local workers: start their fork server now (its imports run beside this
    process's work: :func:`nnpid_cosim.experiments.fork_server.start`) and meanwhile import
    what storing the first results needs (:func:`~nnpid_cosim.experiments.sweep.store.
    warm_pyarrow`)."""
    if scheduler is None and jobs > 1:
        fork_server.start()
        warm_pyarrow()


def _modes_of(config: RunConfig) -> tuple[str, ...]:
    """The stored modes a run of ``config`` may have, what it runs in last: ``"auto"`` is
    stored as what it resolves to (accelerated on the analytical plant, normal on the FMU)
    and, in stores written before that, as ``"auto"``."""
    if config.mode != "auto":
        return (config.mode,)
    return ("auto", "normal" if config.plant == "fmu" else "accelerated")


def run_sweep(
    spec: SweepSpec,
    out_dir: str | os.PathLike,
    *,
    jobs: int | None = None,
    scheduler: Any = None,
    resume: bool = False,
    progress: bool = True,
    stream: Any = None,
    on_result: Callable[[RunResult], None] | None = None,
    flush_seconds: float = 5.0,
    summary: bool = True,
    batch_size: int = BATCH_SIZE,
) -> SweepResult:
    """Run every run of a spec not yet in ``out_dir``'s store; write the summary.

    The sweep preset of :func:`run_campaign`: the runs of :func:`expand`, traces named by
    run id when the spec asks for them, no ``metrics.csv``; at the end ``summary.md``,
    ``summary.csv``, ``summary_overall.csv``, ``figures/`` (with ``summary``) and the
    session record ``sweep.json``. A folder with results needs ``resume``. The other
    parameters are those of :func:`run_campaign`.
    """
    root = Path(out_dir)
    configs = expand(spec)
    pool = _sweep_pool(jobs, scheduler) if summary else None

    def prepare() -> None:
        atomic_write_text(root / "spec.toml", spec.text)

    def finish(outcome: SweepResult) -> None:
        if summary:  # the figures drawn by the sweep's workers, when they run
            outcome.files = write_summary(root, spec, configs, pool)
        _write_session(root, spec, outcome, jobs or os.cpu_count() or 1)

    root.mkdir(parents=True, exist_ok=True)
    if pool is not None:
        fork_server.start(figures=True)  # its workers draw the figures: matplotlib preloaded
    try:
        return run_campaign(
            configs, root, jobs=jobs, scheduler=scheduler, resume=resume, progress=progress,
            stream=stream, on_result=on_result, flush_seconds=flush_seconds,
            traces="run_id" if spec.traces else None, csv_views=False,
            store=_store_for(root, spec), prepare=prepare, finish=finish,
            batch_size=batch_size, pool=pool,
        )  # fmt: skip
    finally:
        if pool is not None:
            pool.close()


def _sweep_pool(jobs: int | None, scheduler: Any) -> WorkerPool | None:
    """The local workers of a sweep, kept after its runs so that they draw its figures
    (None: no local workers, or ``jobs`` is refused by :func:`run_campaign`)."""
    n = os.cpu_count() or 1 if jobs is None else jobs
    if scheduler is not None or isinstance(n, bool) or not isinstance(n, int) or n < 2:
        return None
    return WorkerPool(n)


def _write_session(root: Path, spec: SweepSpec, outcome: SweepResult, jobs: int) -> None:
    import platform

    counts = Counter(r.status for r in outcome.results)
    info = {
        "name": spec.name,
        "spec": spec.source,
        "engine": outcome.engine,
        "jobs": jobs,
        "mode": spec.mode,
        "modes_run": sorted({r.mode for r in outcome.results if r.mode}),
        "batch_size": outcome.batch_size,
        "machine": {
            "host": socket.gethostname(),
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
        },
        "runs_in_spec": len(outcome.configs),
        "already_done": outcome.skipped,
        "ran": len(outcome.results),
        "ok": counts[RunStatus.OK],
        "diverged": counts[RunStatus.DIVERGED],
        "failed": counts[RunStatus.FAILED],
        "lost": len(outcome.lost),
        "interrupted": outcome.interrupted,
        "complete": outcome.complete,
        "wall_time_s": round(outcome.wall_time_s, 3),
        "run_time_s": round(sum(r.wall_time_s for r in outcome.results), 3),
        "files": {k: str(v) for k, v in outcome.files.items()},
    }
    atomic_write_text(root / "sweep.json", json.dumps(info, indent=2))
