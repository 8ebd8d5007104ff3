"""Throughput of ``nnpid-cosim sweep``: runs per second per engine, and the Dask overhead.

Three engines run the same sweep (pid and nnpid-ac on ``no-load``, one run per seed):

- ``jobs=1``: every run in this process;
- ``jobs=2``: a local pool of 2 processes (forked from a preloaded fork server);
- Dask: a ``LocalCluster`` of 2 single-threaded worker processes on 127.0.0.1, reached
  through its scheduler address as ``--scheduler`` would.

For each engine and run length it reports the wall time of the whole session (start-up,
runs, store; no summary), the time to the first finished run (start-up), and the steady
rate after it (runs per second between the first and the last result). Very short runs
(``--short-t-end``, 2 simulated steps by default) measure the cost of dispatching one run:
``(T_engine - T_in-process) / N`` per run. The summary (tables and figures) is timed once.
The load average is printed before and after: on a shared machine the rates are only
comparable at a low load.

Usage::

    python benchmarks/bench_sweep.py [--runs 40] [--t-end 1.0] [--short-runs 200]
                                     [--repeats 3] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import machine_description  # noqa: E402

from nnpid_cosim.experiments.sweep import loads_spec, run_sweep, write_summary  # noqa: E402


def _spec(n_runs: int, t_end: float):
    n_seeds = max(1, n_runs // 2)
    return loads_spec(
        f'name = "bench"\ncontrollers = ["pid", "nnpid-ac"]\nscenarios = ["no-load"]\n'
        f"seeds = {{ first = 1000, count = {n_seeds} }}\n[run]\nt_end = {t_end!r}\n"
        '[summary]\nmetrics = ["iae_deg_s", "overshoot_pct"]\n'
    )


def _time_session(spec, **engine) -> dict[str, float]:
    stamps: list[float] = []
    folder = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    try:
        start = time.perf_counter()
        result = run_sweep(
            spec, folder, progress=False, summary=False,
            on_result=lambda r: stamps.append(time.perf_counter()), **engine,
        )  # fmt: skip
        total = time.perf_counter() - start
        assert result.complete, "a benchmark run failed"
        run_time = sum(r.wall_time_s for r in result.results)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    n = len(stamps)
    steady = (n - 1) / (stamps[-1] - stamps[0]) if n > 1 and stamps[-1] > stamps[0] else 0.0
    return {
        "runs": n,
        "wall_s": total,
        "runs_per_s": n / total,
        "first_result_s": stamps[0] - start,
        "steady_runs_per_s": steady,
        "mean_run_s": run_time / n,
    }


def _load() -> str:
    try:
        return ", ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:  # pragma: no cover - not available
        return "n/a"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=40, help="runs per engine (default 40)")
    parser.add_argument("--t-end", type=float, default=1.0, help="simulated s per run (1.0)")
    parser.add_argument("--short-runs", type=int, default=200, help="short runs per engine")
    parser.add_argument("--short-t-end", type=float, default=0.002, help="short run length (s)")
    parser.add_argument("--repeats", type=int, default=3, help="sessions per engine (best)")
    parser.add_argument("--no-dask", action="store_true", help="skip the Dask engine")
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = parser.parse_args(argv)

    print(f"machine: {machine_description()}")
    print("load average at the start (1, 5, 15 min): " + _load())
    cluster = None
    engines: list[tuple[str, dict]] = [("in process (jobs=1)", {"jobs": 1}),
                                       ("local pool (jobs=2)", {"jobs": 2})]  # fmt: skip
    if not args.no_dask:
        from distributed import LocalCluster

        cluster = LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address=None, silence_logs=50,
        )  # fmt: skip
        engines.append(("dask LocalCluster (2 workers)", {"scheduler": cluster.scheduler_address}))
    report: dict[str, dict] = {}
    try:
        # warm up: compiled plant step on disk, fork server and Dask workers imported
        for _, engine in engines:
            _time_session(_spec(4, 0.01), **engine)
        for label, (n, t_end) in (("long", (args.runs, args.t_end)),
                                  ("short", (args.short_runs, args.short_t_end))):  # fmt: skip
            spec = _spec(n, t_end)
            sessions: dict[str, list[dict[str, float]]] = {name: [] for name, _ in engines}
            for _ in range(args.repeats):  # interleaved, so a busy spell hits every engine
                for name, engine in engines:
                    sessions[name].append(_time_session(spec, **engine))
            print(
                f"\n{label} runs: {len(spec.seeds) * 2} runs of {t_end:g} s simulated; best "
                f"of {args.repeats} sessions (median wall time in the last column)"
            )
            print(
                f"{'engine':32s} {'wall s':>8s} {'runs/s':>8s} {'first s':>8s} "
                f"{'steady/s':>9s} {'s/run':>8s} {'median s':>9s}"
            )
            for name, _ in engines:
                r = dict(min(sessions[name], key=lambda x: x["wall_s"]))
                r["median_wall_s"] = statistics.median(x["wall_s"] for x in sessions[name])
                report[f"{label}: {name}"] = r
                print(
                    f"{name:32s} {r['wall_s']:8.2f} {r['runs_per_s']:8.2f} "
                    f"{r['first_result_s']:8.2f} {r['steady_runs_per_s']:9.2f} "
                    f"{r['mean_run_s']:8.4f} {r['median_wall_s']:9.2f}"
                )
        base = report["short: in process (jobs=1)"]
        print("\ndispatch cost per run (short runs, wall time over in-process, per run):")
        for name, _ in engines[1:]:
            r = report[f"short: {name}"]
            extra = (r["wall_s"] - base["wall_s"]) / r["runs"]
            print(f"  {name:32s} {1e3 * extra:+8.2f} ms/run (total {r['wall_s']:.2f} s "
                  f"vs {base['wall_s']:.2f} s)")  # fmt: skip
        if cluster is not None:
            pool, dask = report["short: local pool (jobs=2)"], report[f"short: {engines[2][0]}"]
            per_run = (dask["wall_s"] - pool["wall_s"]) / dask["runs"]
            print(f"  Dask over the local pool: {1e3 * per_run:+.2f} ms/run")
            report["dask_over_pool_ms_per_run"] = {"value": 1e3 * per_run}
        # the summary of a long sweep
        folder = Path(tempfile.mkdtemp(prefix="bench_sweep_summary_"))
        try:
            spec = _spec(args.runs, args.t_end)
            run_sweep(spec, folder, jobs=2, progress=False, summary=False)
            start = time.perf_counter()
            files = write_summary(folder, spec)
            took = time.perf_counter() - start
            print(f"\nsummary of {args.runs} runs: {took:.2f} s ({len(files)} files)")
            report["summary"] = {"wall_s": took, "files": len(files)}
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    finally:
        if cluster is not None:
            cluster.close()
    print("load average at the end (1, 5, 15 min): " + _load())
    if args.json:
        args.json.write_text(json.dumps({"machine": machine_description(), **report}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
