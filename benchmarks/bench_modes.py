"""A sweep in the two run modes: when does the accelerated mode pay for its compile?

For each controller (``pid``, ``nnpid-ac``) a sweep of N runs of one diagram structure
(``no-load``, N seeds, ``--t-end`` s each) runs with ``jobs=1`` and ``jobs=2`` in

- ``normal`` mode (the Python master);
- ``accelerated`` mode, cold: a cache folder without the accelerated loop, so gcc compiles
  it in the session (the plant's and the laws' compiled C are copied in: only the loop is
  cold); with ``jobs=2`` one worker compiles and the other waits for it on the cache lock;
- ``accelerated`` mode, warm: the loop's library on disk from the cold session (each new
  worker process still builds the CasADi step and generates its C to hash it, ~0.2 s).

Every session is a fresh Python process (``--session``), as ``nnpid-cosim sweep`` is, so
nothing is cached in memory between sessions. It reports the session's wall time (the
engine's start-up, every run, the store; no summary), the median wall time of one run
inside the workers (the first run of a worker carries the loop's compile or load), and the
break-even: the number of runs of one structure from which the accelerated session is
faster than the normal one, cold and warm, from ``T(N) = T_fixed + N t_run / jobs`` with
t_run the median run. The load average is printed before and after.

Usage::

    python benchmarks/bench_modes.py [--runs 40] [--t-end 5.0] [--jobs 1 2]
                                     [--controllers pid nnpid-ac] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from machine import machine_description  # noqa: E402


def _spec_text(controller: str, n_runs: int, t_end: float, mode: str) -> str:
    return (
        f'name = "bench-modes"\ncontrollers = ["{controller}"]\nscenarios = ["no-load"]\n'
        f"seeds = {{ first = 1000, count = {n_runs} }}\n"
        f'[run]\nt_end = {t_end!r}\nmode = "{mode}"\n'
    )


def _session(controller: str, n_runs: int, t_end: float, mode: str, jobs: int) -> None:
    """One sweep in this process; prints one JSON line."""
    from nnpid_cosim.experiments.sweep import loads_spec, run_sweep

    spec = loads_spec(_spec_text(controller, n_runs, t_end, mode))
    stamps: list[float] = []
    folder = Path(tempfile.mkdtemp(prefix="bench_modes_"))
    try:
        start = time.perf_counter()
        result = run_sweep(
            spec, folder, jobs=jobs, progress=False, summary=False,
            on_result=lambda r: stamps.append(time.perf_counter()),
        )  # fmt: skip
        wall = time.perf_counter() - start
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    bad = [r.error for r in result.results if r.status != "ok"]
    if bad or not result.complete:
        raise SystemExit(f"a benchmark run did not finish ok: {bad[:1]}")
    times = sorted(r.wall_time_s for r in result.results)
    print(json.dumps({
        "wall_s": wall, "runs": len(result.results), "first_result_s": stamps[0] - start,
        "mean_run_s": sum(times) / len(times), "median_run_s": times[len(times) // 2],
        "slowest_run_s": times[-1],
    }))  # fmt: skip


def _run_session(args: argparse.Namespace, controller: str, mode: str, jobs: int,
                 cache: Path) -> dict:  # fmt: skip
    command = [sys.executable, __file__, "--session", controller, mode, str(jobs),
               "--runs", str(args.runs), "--t-end", repr(args.t_end)]  # fmt: skip
    env = {**os.environ, "NNPID_COSIM_CACHE": str(cache)}
    start = time.perf_counter()
    done = subprocess.run(command, env=env, capture_output=True, text=True)
    process = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"session {controller} {mode} jobs={jobs} failed:\n{done.stderr}")
    out = json.loads(done.stdout.strip().splitlines()[-1])
    out["process_s"] = process  # with Python's start-up and the imports
    return out


def _cold_cache(warm: Path, root: Path) -> Path:
    """A cache folder with the warm one's libraries but no accelerated loop."""
    folder = Path(tempfile.mkdtemp(prefix="cold_", dir=root))
    for f in warm.iterdir():
        if f.is_file() and f.suffix == ".so" and not f.name.startswith("nnpid_accel_"):
            shutil.copy2(f, folder / f.name)
    return folder


def _load() -> str:
    try:
        return ", ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:  # pragma: no cover - not available
        return "n/a"


def _break_even(normal: dict, fast: dict, jobs: int) -> float:
    """Runs of one structure from which ``fast`` beats ``normal``: T = T_fixed + N t / jobs."""
    n = normal["runs"]
    # the median run is the steady cost of one run; the compile lands in the fixed part
    t_normal, t_fast = normal["median_run_s"], fast["median_run_s"]
    fixed_normal = normal["wall_s"] - n * t_normal / jobs
    fixed_fast = fast["wall_s"] - n * t_fast / jobs
    saved = (t_normal - t_fast) / jobs
    if saved <= 0:
        return float("inf")
    return max(0.0, (fixed_fast - fixed_normal) / saved)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=40, help="runs per sweep (default 40)")
    parser.add_argument("--t-end", type=float, default=5.0, help="simulated s per run (5.0)")
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2], help="engines (1 2)")
    parser.add_argument("--controllers", nargs="+", default=["pid", "nnpid-ac"])
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    parser.add_argument("--session", nargs=3, metavar=("CONTROLLER", "MODE", "JOBS"),
                        help=argparse.SUPPRESS)  # fmt: skip
    args = parser.parse_args(argv)
    if args.session:
        controller, mode, jobs = args.session
        _session(controller, args.runs, args.t_end, mode, int(jobs))
        return 0

    from nnpid_cosim.plants.compiled import cache_dir

    print(f"machine: {machine_description()}")
    print("load average at the start (1, 5, 15 min): " + _load())
    warm = cache_dir()
    root = Path(tempfile.mkdtemp(prefix="bench_modes_caches_"))
    report: dict[str, dict] = {}
    try:
        for controller in args.controllers:
            # warm up: the plant's and the law's compiled C in the shared cache
            _run_session(argparse.Namespace(runs=1, t_end=0.01), controller, "normal", 1, warm)
            for jobs in args.jobs:
                cold = _cold_cache(warm, root)
                rows = {
                    "normal": _run_session(args, controller, "normal", jobs, warm),
                    "accelerated, cold cache": _run_session(
                        args, controller, "accelerated", jobs, cold
                    ),
                    "accelerated, warm cache": _run_session(
                        args, controller, "accelerated", jobs, cold
                    ),
                }
                print(
                    f"\n{controller}, jobs={jobs}: {args.runs} runs of {args.t_end:g} s "
                    "(no-load, one structure)"
                )
                print(f"{'mode':26s} {'session s':>10s} {'process s':>10s} {'first s':>8s} "
                      f"{'median s/run':>12s} {'slowest s':>9s}")  # fmt: skip
                for name, r in rows.items():
                    report[f"{controller} jobs={jobs} {name}"] = r
                    print(f"{name:26s} {r['wall_s']:10.2f} {r['process_s']:10.2f} "
                          f"{r['first_result_s']:8.2f} {r['median_run_s']:12.3f} "
                          f"{r['slowest_run_s']:9.2f}")  # fmt: skip
                for kind in ("cold", "warm"):
                    n = _break_even(rows["normal"], rows[f"accelerated, {kind} cache"], jobs)
                    report[f"{controller} jobs={jobs} break-even {kind}"] = {"runs": n}
                    print(f"  accelerated pays off from {n:.1f} runs of one structure "
                          f"({kind} cache)")  # fmt: skip
    finally:
        shutil.rmtree(root, ignore_errors=True)
    print("\nload average at the end (1, 5, 15 min): " + _load())
    if args.json:
        args.json.write_text(json.dumps({"machine": machine_description(), **report}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
