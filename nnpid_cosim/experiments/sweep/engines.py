"""The engines of a campaign: in this process, a local pool from a fork server, a Dask
cluster. Each is a generator of :class:`~nnpid_cosim.experiments.sweep.worker.RunResult` that stops
starting runs once its :class:`~nnpid_cosim.experiments.sweep.interrupt.InterruptGuard` is
requested. The local engines take the runs in units
(:func:`~nnpid_cosim.experiments.sweep.batches.plan_units`: runs of one structure run as one
batch); the Dask engine takes them one by one.
"""

from __future__ import annotations

import contextlib
import shutil
import signal
import tempfile
from collections import Counter, deque
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from nnpid_cosim.experiments import fork_server
from nnpid_cosim.experiments.sweep.batches import TraceTarget, Unit, run_unit, run_unit_in_pool
from nnpid_cosim.experiments.sweep.expand import RunConfig
from nnpid_cosim.experiments.sweep.interrupt import InterruptGuard, ignore_sigint
from nnpid_cosim.experiments.sweep.variables import SweepError
from nnpid_cosim.experiments.sweep.worker import RunResult, run_config
from nnpid_cosim.run_status import RunStatus

__all__ = ["WorkerPool", "serial_results", "pool_results", "dask_results", "engine_name"]


def failed_result(config: RunConfig, error: str) -> RunResult:
    """The result of a run that failed before a worker returned it (``error``: why), no
    rows, recorded as run by the master."""
    return RunResult(config, RunStatus.FAILED, [], error=error, worker="(master)")


def _mp_context() -> Any:
    """A fork server that has imported the simulation code (POSIX), else spawn
    (:func:`nnpid_cosim.experiments.fork_server.context`).

    Workers forked from it start in milliseconds instead of importing numpy, scipy and
    casadi again (seconds each), which also makes restarting a broken pool cheap. The fork
    server is a single-threaded process of its own, so forking it is safe.
    """
    return fork_server.context()


class WorkerPool:
    """Local worker processes that several campaigns share, one after the other.

    ``reproduce`` runs its main campaign, the claim variants and every setting-replicate
    pair on one pool: the workers start once, and keep what they built from one campaign to
    the next (the compiled laws and loops they loaded, the controllers' CasADi functions),
    instead of a new pool per campaign building it all again. The pool starts with the first
    campaign that needs it (:meth:`executor`); when a worker dies it is replaced by a new
    one (:meth:`discard`), as a campaign's own pool is. Use it as a context manager (the
    workers end with it) or call :meth:`close`.

    Parameters
    ----------
    jobs : int
        Worker processes (>= 1).
    """

    def __init__(self, jobs: int):
        if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
            raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
        self.jobs = jobs
        self._executor: ProcessPoolExecutor | None = None

    def executor(self) -> ProcessPoolExecutor:
        """The running pool (started on the first call, after :meth:`discard`, and when a
        worker died while the pool was idle: a broken pool refuses every unit)."""
        if self._executor is not None and getattr(self._executor, "_broken", False):
            self.discard(wait=False)
        if self._executor is None:
            self._executor = ProcessPoolExecutor(
                max_workers=self.jobs, mp_context=_mp_context(), initializer=ignore_sigint
            )
        return self._executor

    @property
    def running(self) -> bool:
        """The workers have started and the pool is not broken (a campaign ran on it)."""
        return self._executor is not None and not getattr(self._executor, "_broken", False)

    def discard(self, wait: bool = True) -> None:
        """End the workers (``wait``: let the running units finish; queued ones are
        cancelled); the next :meth:`executor` starts new ones."""
        if self._executor is not None:
            executor, self._executor = self._executor, None
            executor.shutdown(wait=wait, cancel_futures=True)

    def close(self) -> None:
        """End the workers, waiting for the running units."""
        self.discard(wait=True)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def serial_results(
    units: Sequence[Unit],
    with_trace: bool,
    stop: InterruptGuard,
    trace_to: TraceTarget | None = None,
) -> Iterator[RunResult]:
    """The results of the units run one after the other in this process."""
    for unit in units:
        if stop.requested:
            return
        yield from run_unit(unit, with_trace, trace_to)


def _signal_name(exitcode: int | None) -> str:
    if exitcode is None:
        return "it ended"
    if exitcode < 0:
        with contextlib.suppress(ValueError):
            return f"it was killed by {signal.Signals(-exitcode).name}"
        return f"it was killed by signal {-exitcode}"
    return f"it exited with status {exitcode}"


def _worker_error(fault_dir: Path, config: RunConfig, exitcodes: dict[int, int]) -> str | None:
    """What the worker that ran ``config`` recorded before it died, or None when it did not
    die in this run (its fault file is empty and its process is not among the dead)."""
    for path in sorted(fault_dir.glob(f"{config.run_id}.*.fault")):
        pid = int(path.name.split(".")[-2])
        text = path.read_text(errors="replace").strip()
        path.unlink(missing_ok=True)
        # an empty file: the worker recorded nothing (it was killed from outside, SIGKILL,
        # or terminated by the pool because another worker died): retried, not blamed
        if not text:
            continue
        lines = [line.strip() for line in text.splitlines() if line.strip()]
        frames = [line for line in lines if line.startswith("File ")]
        what = lines[0] if lines else "no Python error recorded"
        where = f"; innermost Python frame: {frames[0]}" if frames else ""
        return (
            f"the worker process {pid} died in this run ({_signal_name(exitcodes.get(pid))}): "
            f"{what}{where}"
        )
    return None


def _exitcodes(pool: ProcessPoolExecutor) -> dict[int, int]:
    """pid -> exit code of the pool's processes that have ended (empty if unknown)."""
    codes = {}
    with contextlib.suppress(Exception):  # the executor's process table is not public API
        for pid, process in dict(getattr(pool, "_processes", None) or {}).items():
            if process.exitcode is not None:
                codes[pid] = process.exitcode
    return codes


def pool_results(
    units: Sequence[Unit],
    jobs: int,
    with_trace: bool,
    stop: InterruptGuard,
    max_strikes: int = 3,
    trace_to: TraceTarget | None = None,
    shared: WorkerPool | None = None,
) -> Iterator[RunResult]:
    """Results from a pool of ``jobs`` spawned processes, restarted when a worker dies.

    At most ``jobs`` units (:func:`~nnpid_cosim.experiments.sweep.batches.plan_units`: a
    batch of runs of one structure, or one run) are in flight, each one running. Every
    worker records a fatal error of its own before it dies
    (:func:`~nnpid_cosim.experiments.sweep.batches.run_unit_in_pool`: faulthandler's report
    in a fault file per unit and process). When the pool breaks, the run whose worker died
    is reported as failed at once with that error (the signal, the Python frame); the other
    units in flight go back in the queue. A unit of several runs goes back as its runs one
    by one, so that a run that kills its worker is found and blamed alone. A death no worker
    recorded (SIGKILL from outside, the out-of-memory killer) gives every single run in
    flight a strike; a run with ``max_strikes`` strikes is reported as failed, with the way
    the workers ended. After ``stop.requested`` the queued units are dropped and the running
    ones finish. With ``trace_to`` the workers write the traces themselves. With ``shared``
    (a :class:`WorkerPool`) the units run on its workers, which are kept when this ends
    (unless units were still in flight), instead of on a pool of their own.
    """
    fault_dir = Path(tempfile.mkdtemp(prefix="nnpid-workers-"))
    traces = (with_trace, trace_to)
    owner = shared if shared is not None else WorkerPool(jobs)
    try:
        yield from _pool_results(units, jobs, traces, stop, max_strikes, fault_dir, owner,
                                 keep=shared is not None)  # fmt: skip
    finally:
        shutil.rmtree(fault_dir, ignore_errors=True)


def _pool_results(
    units: Sequence[Unit],
    jobs: int,
    traces: tuple[bool, TraceTarget | None],
    stop: InterruptGuard,
    max_strikes: int,
    fault_dir: Path,
    owner: WorkerPool,
    keep: bool,
) -> Iterator[RunResult]:
    queue: deque[Unit] = deque(units)
    strikes: Counter[str] = Counter()
    window = min(jobs, owner.jobs)  # every submitted unit is running: after Ctrl-C no other starts
    faults = str(fault_dir)
    while queue and not stop.requested:
        pool = owner.executor()
        inflight: dict[Future, Unit] = {}
        broken = False
        fill = (pool, inflight, queue, window, stop, traces, faults)
        try:
            while not broken and (inflight or (queue and not stop.requested)):
                if stop.requested:  # drop what has not started; let the rest finish
                    for future in [f for f in inflight if f.cancel()]:
                        del inflight[future]
                    if not inflight:
                        break
                _fill(*fill)
                finished, _ = wait(inflight, timeout=0.5, return_when=FIRST_COMPLETED)
                ready: list[RunResult] = []
                for future in finished:
                    exc = future.exception()
                    if isinstance(exc, BrokenProcessPool):
                        broken = True  # handled with the others below
                        continue
                    unit = inflight.pop(future)
                    if exc is None:
                        ready += future.result()
                    else:  # e.g. the result could not be pickled
                        ready += [failed_result(c, f"{type(exc).__name__}: {exc}") for c in unit]
                if not broken:  # keep the workers busy while the caller writes these results
                    _fill(*fill)
                yield from ready
            if broken:
                yield from _after_break(pool, inflight, queue, strikes, max_strikes, fault_dir)
                inflight.clear()
        finally:
            if broken or inflight or not keep:  # a shared pool is kept only when idle
                owner.discard(wait=not broken)


def _fill(
    pool: ProcessPoolExecutor,
    inflight: dict[Future, Unit],
    queue: deque[Unit],
    window: int,
    stop: InterruptGuard,
    traces: tuple[bool, TraceTarget | None],
    faults: str,
) -> None:
    """Submit queued units until ``window`` are in flight (none after ``stop.requested``)."""
    with_trace, trace_to = traces
    while queue and len(inflight) < window and not stop.requested:
        unit = queue.popleft()
        inflight[pool.submit(run_unit_in_pool, unit, with_trace, faults, trace_to)] = unit


def _after_break(
    pool: ProcessPoolExecutor,
    inflight: dict[Future, Unit],
    queue: deque[Unit],
    strikes: Counter[str],
    max_strikes: int,
    fault_dir: Path,
) -> Iterator[RunResult]:
    """After the pool broke: the results of the units that finished, the failure of the
    run whose worker recorded its death, and the other units back in ``queue`` (a unit of
    several runs as its single runs; a single run with a strike when no worker recorded
    anything)."""
    requeue: list[Unit] = []
    for future, unit in inflight.items():
        if future.done() and not future.cancelled() and future.exception() is None:
            yield from future.result()  # finished before the pool broke
        else:
            requeue.append(unit)
    exitcodes = _exitcodes(pool)
    errors = {u[0].run_id: _worker_error(fault_dir, u[0], exitcodes) for u in requeue}
    back: list[Unit] = []
    for unit in requeue:
        error = errors[unit[0].run_id]
        if len(unit) > 1:  # its runs one by one: the one that kills its worker is found
            back += [(config,) for config in unit]
        elif error:
            yield failed_result(unit[0], error)
        elif any(errors.values()):  # another worker said which run killed it
            back.append(unit)
        else:
            back.append(unit)
            strikes[unit[0].run_id] += 1
    if not any(errors.values()):
        deaths = sorted({_signal_name(c) for c in exitcodes.values() if c != 0})
        how = f" (last time: {', '.join(deaths)})" if deaths else ""
        for unit in [u for u in back if len(u) == 1 and strikes[u[0].run_id] >= max_strikes]:
            back.remove(unit)
            yield failed_result(
                unit[0],
                f"a worker process died while this run was in flight, "
                f"{max_strikes} times{how}; no worker recorded an error of its own",
            )
    queue.extendleft(reversed(back))


def dask_results(
    configs: Sequence[RunConfig],
    scheduler: Any,
    with_trace: bool,
    lost: list[RunConfig],
    stop: InterruptGuard,
) -> Iterator[RunResult]:
    """Results from a Dask distributed cluster (``scheduler``: address or ``Client``).

    Runs whose futures are lost (cancelled, the cluster went away) are appended to
    ``lost``; a run that killed its workers too often (``KilledWorker``) is a failure.
    After ``stop.requested`` the runs not finished are cancelled.
    """
    try:
        from distributed import Client, as_completed
    except ImportError:  # pragma: no cover - dask is an optional dependency
        raise SweepError(
            "--scheduler needs dask and distributed: pip install dask distributed"
        ) from None
    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler, timeout="20s", set_as_default=False) if own else scheduler
    except OSError as exc:
        raise SweepError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    try:
        futures = client.map(
            run_config,
            list(configs),
            with_trace=with_trace,
            key=[f"nnpid-sweep-{c.run_id}" for c in configs],
        )
        by_key = {f.key: c for f, c in zip(futures, configs, strict=True)}
        pending = set(futures)
        try:
            for future in as_completed(futures, loop=client.loop):
                pending.discard(future)
                config = by_key[future.key]
                if future.status == "finished":
                    result = future.result()
                elif future.status == "error":
                    exc = future.exception()
                    if type(exc).__name__ == "KilledWorker":
                        result = failed_result(config, f"KilledWorker: {exc}")
                    else:
                        result = failed_result(config, f"{type(exc).__name__}: {exc}")
                else:  # cancelled or lost with the cluster
                    lost.append(config)
                    future.release()
                    continue
                future.release()
                yield result
                if stop.requested:
                    break
        finally:
            if pending:
                client.cancel(list(pending))
    finally:
        if own:
            client.close()


def engine_name(jobs: int, scheduler: Any) -> str:
    """The name of the engine that runs a campaign of ``jobs`` processes, or on a Dask
    ``scheduler`` (an address or a client; None: no Dask)."""
    if scheduler is not None:
        return f"dask ({scheduler if isinstance(scheduler, str) else 'client'})"
    return "in process" if jobs == 1 else f"local pool ({jobs} processes)"
