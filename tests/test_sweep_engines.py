"""The sweep's engines: a Dask cluster and the local pool (also when a worker is killed)
give the reference results bit for bit.

The Dask tests use a ``LocalCluster`` on the loopback interface with 2 single-threaded
worker processes.
"""

from __future__ import annotations

import multiprocessing
import os
import signal

import pytest
from sweep_helpers import _assert_bit_identical, _spec, _table

from nnpid_cosim.experiments.sweep import (
    run_sweep,
)

pq = pytest.importorskip("pyarrow.parquet")


# --------------------------------------------------------------------------------------------
# engines
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
        dashboard_address=None, silence_logs=50,
    )  # fmt: skip
    yield cluster
    cluster.close()


def test_dask_gives_the_same_results_bit_for_bit(reference, dask_cluster, tmp_path):
    _, expected = reference
    result = run_sweep(
        _spec(), tmp_path, scheduler=dask_cluster.scheduler_address, progress=False,
        summary=False,
    )  # fmt: skip
    assert result.complete and result.engine.startswith("dask")
    got = _table(tmp_path)
    _assert_bit_identical(got, expected)
    workers = set(got.column("worker").to_pylist())
    assert all(str(os.getpid()) not in w for w in workers)  # ran in the cluster's processes


def test_pool_survives_a_killed_worker_bit_for_bit(reference, tmp_path):
    _, expected = reference
    killed: list[int] = []

    def kill_a_worker(result):
        if not killed:  # a process of the sweep's pool (not of the Dask cluster's nannies)
            pool = [p for p in multiprocessing.active_children()
                    if isinstance(p, multiprocessing.context.ForkServerProcess)]  # fmt: skip
            os.kill(pool[-1].pid, signal.SIGKILL)
            killed.append(pool[-1].pid)

    result = run_sweep(
        _spec(), tmp_path, jobs=2, progress=False, summary=False, on_result=kill_a_worker
    )
    assert killed and result.complete and not result.failures
    got = _table(tmp_path)
    assert got.num_rows == 12 * 4
    workers = {w.rsplit(":", 1)[1] for w in got.column("worker").to_pylist()}
    assert len(workers) >= 3  # the 2 first workers and at least one of the restarted pool
    _assert_bit_identical(got, expected)


def _shared_campaign(tmp_path, name, pool, on_result=None):
    from nnpid_cosim.experiments.sweep import expand, run_campaign
    from nnpid_cosim.experiments.sweep.store import _store_for

    spec, root = _spec(), tmp_path / name
    return run_campaign(expand(spec), root, jobs=2, progress=False, traces=None,
                        csv_views=False, store=_store_for(root, spec), pool=pool,
                        on_result=on_result)  # fmt: skip


def _workers(folder) -> set[str]:
    return {w.rsplit(":", 1)[1] for w in _table(folder).column("worker").to_pylist()}


def test_campaigns_on_a_shared_pool_run_in_the_same_workers_bit_for_bit(reference, tmp_path):
    from nnpid_cosim.experiments.sweep.engines import WorkerPool

    _, expected = reference
    with WorkerPool(2) as pool:
        first = _shared_campaign(tmp_path, "a", pool)
        second = _shared_campaign(tmp_path, "b", pool)
        alive = {p.pid for p in multiprocessing.active_children()
                 if isinstance(p, multiprocessing.context.ForkServerProcess)}  # fmt: skip
    assert first.complete and second.complete
    # the second campaign ran on the first one's workers, which were still alive after it
    assert _workers(tmp_path / "b") == _workers(tmp_path / "a")
    assert {int(pid) for pid in _workers(tmp_path / "a")} <= alive
    for folder in ("a", "b"):
        _assert_bit_identical(_table(tmp_path / folder), expected)
    # the workers end with the pool
    assert not {p.pid for p in multiprocessing.active_children()} & alive


def test_a_shared_pool_replaces_a_killed_worker_for_the_next_campaign(reference, tmp_path):
    from nnpid_cosim.experiments.sweep.engines import WorkerPool

    _, expected = reference
    killed: list[int] = []

    def kill_a_worker(result):
        if not killed:
            pool = [p for p in multiprocessing.active_children()
                    if isinstance(p, multiprocessing.context.ForkServerProcess)]  # fmt: skip
            os.kill(pool[-1].pid, signal.SIGKILL)
            killed.append(pool[-1].pid)

    with WorkerPool(2) as pool:
        first = _shared_campaign(tmp_path, "a", pool, on_result=kill_a_worker)
        second = _shared_campaign(tmp_path, "b", pool)
    assert killed and first.complete and not first.failures
    assert second.complete and not second.failures
    assert str(killed[0]) not in _workers(tmp_path / "b")
    for folder in ("a", "b"):
        _assert_bit_identical(_table(tmp_path / folder), expected)


@pytest.mark.parametrize("jobs", [0, -1, 1.5, True, "2"])
def test_a_worker_pool_refuses_a_bad_number_of_jobs(jobs):
    from nnpid_cosim.experiments.sweep.engines import WorkerPool

    with pytest.raises(ValueError, match=r"jobs must be an integer >= 1, got "):
        WorkerPool(jobs)


def test_a_shared_pool_whose_worker_died_while_idle_starts_new_workers(reference, tmp_path):
    import time

    from nnpid_cosim.experiments.sweep.engines import WorkerPool

    _, expected = reference
    with WorkerPool(2) as pool:
        _shared_campaign(tmp_path, "a", pool)
        for pid in _workers(tmp_path / "a"):  # between the campaigns: the pool breaks
            os.kill(int(pid), signal.SIGKILL)
        deadline = time.monotonic() + 30
        while not getattr(pool._executor, "_broken", False) and time.monotonic() < deadline:
            time.sleep(0.05)
        second = _shared_campaign(tmp_path, "b", pool)
    assert second.complete and not second.failures
    assert not _workers(tmp_path / "b") & _workers(tmp_path / "a")
    _assert_bit_identical(_table(tmp_path / "b"), expected)
