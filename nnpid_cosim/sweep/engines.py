"""Running a sweep (:func:`run_sweep`): the engines (in this process, a local pool from a
fork server, a Dask cluster), Ctrl-C handling, the progress display, the folder lock, and
the session record ``sweep.json``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import socket
import sys
import time
from collections import Counter, deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from ..experiments import InterruptGuard, ignore_sigint
from .expand import RunConfig, expand
from .spec import SweepError, SweepSpec
from .store import _store_for
from .summary import write_summary
from .worker import RunResult, code_version, run_config

__all__ = [
    "SweepResult",
    "run_sweep",
]


def _failed(config: RunConfig, error: str) -> RunResult:
    return RunResult(config, "failed", [], error=error, worker="(master)")


def _write_trace(root: Path, result: RunResult) -> None:
    from ..scenarios import ScenarioRun

    path = root / "traces" / f"{result.config.run_id}.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".csv.tmp")
    header = ",".join(ScenarioRun.TRACE_COLUMNS)
    np.savetxt(tmp, result.trace, fmt="%.10g", delimiter=",", header=header, comments="")
    os.replace(tmp, path)


def _mp_context() -> Any:
    """A fork server that has imported the simulation code (POSIX), else spawn.

    Workers forked from it start in milliseconds instead of importing numpy, scipy and
    casadi again (seconds each), which also makes restarting a broken pool cheap. The fork
    server is a single-threaded process of its own, so forking it is safe.
    """
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():  # pragma: no cover
        return get_context("spawn")
    context = get_context("forkserver")
    with contextlib.suppress(Exception):
        context.set_forkserver_preload(["nnpid_cosim.sweep", "nnpid_cosim.scenarios"])
    return context


def _serial_results(
    configs: Sequence[RunConfig], with_trace: bool, stop: InterruptGuard
) -> Iterator[RunResult]:
    for config in configs:
        if stop.requested:
            return
        yield run_config(config, with_trace)


def _pool_results(
    configs: Sequence[RunConfig],
    jobs: int,
    with_trace: bool,
    stop: InterruptGuard,
    max_strikes: int = 3,
) -> Iterator[RunResult]:
    """Results from a pool of ``jobs`` spawned processes, restarted when a worker dies.

    At most ``2 * jobs`` runs are in flight. When the pool breaks (a worker process died)
    the runs in flight get a strike each and go back in the queue; a run with
    ``max_strikes`` strikes is reported as failed. After ``stop.requested`` the queued runs
    are dropped and the running ones finish.
    """
    queue = deque(configs)
    strikes: Counter[str] = Counter()
    window = 2 * jobs
    while queue and not stop.requested:
        pool = ProcessPoolExecutor(
            max_workers=jobs, mp_context=_mp_context(), initializer=ignore_sigint
        )
        inflight: dict[Future, RunConfig] = {}
        broken = False
        try:
            while not broken and (inflight or (queue and not stop.requested)):
                if stop.requested:  # drop what has not started; let the rest finish
                    for future in [f for f in inflight if f.cancel()]:
                        del inflight[future]
                    if not inflight:
                        break
                while queue and len(inflight) < window and not stop.requested:
                    config = queue.popleft()
                    inflight[pool.submit(run_config, config, with_trace)] = config
                finished, _ = wait(inflight, timeout=0.5, return_when=FIRST_COMPLETED)
                for future in finished:
                    exc = future.exception()
                    if isinstance(exc, BrokenProcessPool):
                        broken = True  # handled with the others below
                        continue
                    config = inflight.pop(future)
                    if exc is None:
                        yield future.result()
                    else:  # e.g. the result could not be pickled
                        yield _failed(config, f"{type(exc).__name__}: {exc}")
            if broken:
                requeue = []
                for future, config in inflight.items():
                    if future.done() and not future.cancelled() and future.exception() is None:
                        yield future.result()  # finished before the pool broke
                    else:
                        requeue.append(config)
                for config in reversed(requeue):
                    strikes[config.run_id] += 1
                    if strikes[config.run_id] >= max_strikes:
                        yield _failed(
                            config,
                            f"a worker process died while this run was in flight, "
                            f"{max_strikes} times",
                        )
                    else:
                        queue.appendleft(config)
                inflight.clear()
        finally:
            pool.shutdown(wait=not broken, cancel_futures=True)


def _dask_results(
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
                        result = _failed(config, f"KilledWorker: {exc}")
                    else:
                        result = _failed(config, f"{type(exc).__name__}: {exc}")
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


def _engine_name(jobs: int, scheduler: Any) -> str:
    if scheduler is not None:
        return f"dask ({scheduler if isinstance(scheduler, str) else 'client'})"
    return "in process" if jobs == 1 else f"local pool ({jobs} processes)"


def _hms(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class _Progress:
    """A bar with the rate and time left on a terminal; plain lines (every ``interval`` s)
    otherwise."""

    def __init__(self, total: int, stream: Any = None, interval: float = 10.0) -> None:
        self.total = total
        self.done = 0
        self.counts: Counter[str] = Counter()
        self.start = time.perf_counter()
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = interval
        self.last = -math.inf

    def text(self) -> str:
        elapsed = time.perf_counter() - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else math.inf
        extra = ", ".join(f"{self.counts[k]} {k}" for k in ("diverged", "failed") if self.counts[k])
        return (
            f"{self.done}/{self.total} runs {100 * self.done / max(self.total, 1):5.1f}% "
            f"{rate:6.2f} runs/s, elapsed {_hms(elapsed)}, left {_hms(left)}"
            + (f" ({extra})" if extra else "")
        )

    def update(self, result: RunResult) -> None:
        self.done += 1
        self.counts[result.status] += 1
        now = time.perf_counter()
        if self.tty:
            width = 30
            filled = int(width * self.done / max(self.total, 1))
            bar = "#" * filled + "." * (width - filled)
            self.stream.write(f"\r[{bar}] {self.text()}"[:160].ljust(100))
            if self.done == self.total:
                self.stream.write("\n")
        elif self.done == self.total or now - self.last >= self.interval or self.done == 1:
            self.stream.write(self.text() + "\n")
            self.last = now
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self.done != self.total:
            self.stream.write("\n")
            self.stream.flush()


@dataclass
class SweepResult:
    """What a session of :func:`run_sweep` did.

    Attributes
    ----------
    configs : list of RunConfig
        Every run of the spec.
    skipped : int
        Runs already in the store (resume).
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
    """

    configs: list[RunConfig]
    skipped: int
    results: list[RunResult]
    lost: list[RunConfig]
    interrupted: bool
    wall_time_s: float
    engine: str
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def failures(self) -> list[RunResult]:
        return [r for r in self.results if r.status == "failed"]

    @property
    def diverged(self) -> list[RunResult]:
        return [r for r in self.results if r.status == "diverged"]

    @property
    def complete(self) -> bool:
        """Every run of the spec is in the store."""
        ok = sum(r.status != "failed" for r in self.results)
        return self.skipped + ok == len(self.configs)


@contextlib.contextmanager
def _folder_lock(root: Path) -> Iterator[None]:
    """One sweep session per folder at a time (an flock on ``DIR/.sweep.lock``)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock
        yield
        return
    handle = open(root / ".sweep.lock", "a+")  # noqa: SIM115 - held for the session
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise SweepError(f"{root} is in use by another sweep session") from None
        yield
    finally:
        handle.close()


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
) -> SweepResult:
    """Run every run of a spec not yet in ``out_dir``'s store; write the summary.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    out_dir : path-like
        Output folder (created); see the docstring of :mod:`nnpid_cosim.sweep` for its contents.
    jobs : int, optional
        Local worker processes (default: all cores); 1 runs in this process. The workers
        are started like ``spawn`` starts them (from a fork server on POSIX), so a script
        that calls this with ``jobs > 1`` needs the ``if __name__ == "__main__":`` guard.
    scheduler : str or distributed.Client, optional
        A Dask scheduler address (``"tcp://host:8786"``) or client: run there instead.
    resume : bool
        Continue a sweep in ``out_dir``; without it a folder with results is an error.
    progress : bool
        Show progress on ``stream`` (default stderr).
    stream : file-like, optional
        Where the progress goes.
    on_result : callable, optional
        Called with each :class:`RunResult` as it is accepted (after buffering it).
    flush_seconds : float
        Finished runs are written to the store at least this often (s); at most this much
        work is run again after the master process is killed.
    summary : bool
        Write the summary tables and figures at the end.

    Returns
    -------
    SweepResult
        Also after Ctrl-C (``interrupted``): the finished runs are stored.

    Raises
    ------
    SweepError
        The folder holds results and ``resume`` is False, the folder is in use, or the
        cluster cannot be reached.
    """
    if jobs is None:
        jobs = os.cpu_count() or 1
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    started = time.perf_counter()
    root = Path(out_dir)
    root.mkdir(parents=True, exist_ok=True)
    configs = expand(spec)
    engine = _engine_name(jobs, scheduler)
    with _folder_lock(root):
        store = _store_for(root, spec)
        if store.has_data() and not resume:
            raise SweepError(
                f"{root} holds the results of a sweep; resume it (--resume) or "
                "choose another folder"
            )
        for bad in store.recover():
            print(f"sweep: {bad.with_suffix('')} was unreadable; set aside as {bad.name}, its "
                  "runs are run again", file=stream or sys.stderr)  # fmt: skip
        (root / "spec.toml").write_text(spec.text, encoding="utf-8")
        done = store.done_ids()
        other = store.code_versions() - {code_version()}
        if done and other:
            print(
                f"sweep: warning: {root} holds runs computed by other code "
                f"({', '.join(sorted(other))}; now {code_version()}); the new runs may not "
                "match them bit for bit",
                file=stream or sys.stderr,
            )
        todo = [c for c in configs if c.run_id not in done]
        skipped = len(configs) - len(todo)
        meter = _Progress(len(todo), stream) if progress and todo else None
        results: list[RunResult] = []
        lost: list[RunConfig] = []
        last_flush = time.perf_counter()
        stop = InterruptGuard(stream).__enter__()
        if not todo:
            source: Iterator[RunResult] = iter(())
        elif scheduler is not None:
            source = _dask_results(todo, scheduler, spec.traces, lost, stop)
        elif jobs == 1 or len(todo) == 1:
            source = _serial_results(todo, spec.traces, stop)
        else:
            source = _pool_results(todo, min(jobs, len(todo)), spec.traces, stop)
        try:
            for result in source:
                if result.trace is not None:
                    _write_trace(root, result)
                    result.trace = None
                store.add(result)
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
            store.flush()
            if meter:
                meter.close()
        interrupted = stop.requested
        outcome = SweepResult(
            configs, skipped, results, lost, interrupted, time.perf_counter() - started, engine
        )
        if summary:
            outcome.files = write_summary(root, spec, configs)
        _write_session(root, spec, outcome, jobs)
    return outcome


def _write_session(root: Path, spec: SweepSpec, outcome: SweepResult, jobs: int) -> None:
    import platform

    counts = Counter(r.status for r in outcome.results)
    info = {
        "name": spec.name,
        "spec": spec.source,
        "engine": outcome.engine,
        "jobs": jobs,
        "machine": {
            "host": socket.gethostname(),
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
        },
        "runs_in_spec": len(outcome.configs),
        "already_done": outcome.skipped,
        "ran": len(outcome.results),
        "ok": counts["ok"],
        "diverged": counts["diverged"],
        "failed": counts["failed"],
        "lost": len(outcome.lost),
        "interrupted": outcome.interrupted,
        "complete": outcome.complete,
        "wall_time_s": round(outcome.wall_time_s, 3),
        "run_time_s": round(sum(r.wall_time_s for r in outcome.results), 3),
        "files": {k: str(v) for k, v in outcome.files.items()},
    }
    tmp = root / "sweep.json.tmp"
    tmp.write_text(json.dumps(info, indent=2))
    os.replace(tmp, root / "sweep.json")
