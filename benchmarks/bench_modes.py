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

With ``--campaigns`` it times instead the campaigns of issue 24, each a fresh process on
``--jobs`` workers (the largest value), in the default ``auto`` mode:

- ``sweep40``: ``nnpid-cosim sweep`` of 40 NNPID-AC runs of 5 s of one structure (``no-load``,
  seeds 1000-1039), process start to summary (``summary.md`` and the figures written), warm
  cache;
- ``protocol628``: the 628 runs of 5 s that were the default ``reproduce`` protocol before the
  adaptation tasks and the baselines (the paper's 4 scenarios and the 4 tasks x the 7
  controllers registered then x the 20 evaluation seeds, a seed-independent controller once
  per scenario without noise; and ``nnpid-ac-ckf3`` on ``no-load`` and ``max-load``), run as
  ``reproduce`` runs them (:func:`~nnpid_cosim.experiments.sweep.run_campaign`: the store,
  ``metrics.csv``, the traces), from a cold cache (an empty cache folder: every law, the arm
  and every loop compiled in the session) and then warm (the same folder again);
- ``reproduce``: today's default ``nnpid-cosim reproduce`` (every output), warm cache; also
  its own ``total_wall_time_s`` and run count from ``run.json``.

Usage::

    python benchmarks/bench_modes.py [--runs 40] [--t-end 5.0] [--jobs 1 2]
                                     [--controllers pid nnpid-ac] [--json out.json]
    python benchmarks/bench_modes.py --campaigns [sweep40 protocol628 reproduce] [--jobs 2]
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


#: the default ``reproduce`` protocol before the adaptation tasks and the baselines: 628 runs
OLD_SCENARIOS = ("no-load", "max-load", "sensor-noise", "disturbance",
                 "small-step", "point-to-point", "sine-tracking", "payload-change")  # fmt: skip
OLD_CONTROLLERS = ("pid", "pid-tuned", "pid-search", "nnpid", "ckf-nnpid", "nnpid-ac",
                   "nnpid-ac-stroud")  # fmt: skip
#: their controllers whose initial state does not depend on the seed (run once per scenario
#: without noise, as reproduce's ``seed_independent`` says)
OLD_SEED_FREE = ("pid", "pid-tuned", "pid-search", "nnpid")


def protocol_628() -> list:
    """The 628 runs of the former default ``reproduce`` protocol (module docstring)."""
    from nnpid_cosim.constants import EVALUATION_SEEDS
    from nnpid_cosim.experiments.ablations import VARIANTS
    from nnpid_cosim.experiments.scenarios import get_scenario
    from nnpid_cosim.experiments.sweep import make_config

    configs = []
    for scenario in OLD_SCENARIOS:
        noisy = get_scenario(scenario).noise_sigma_deg > 0
        for controller in OLD_CONTROLLERS:
            once = controller in OLD_SEED_FREE and not noisy
            for seed in EVALUATION_SEEDS[:1] if once else EVALUATION_SEEDS:
                configs.append(make_config(scenario, controller, seed))
    variant = VARIANTS["nnpid-ac-ckf3"]
    for scenario in ("no-load", "max-load"):
        for seed in EVALUATION_SEEDS:
            configs.append(make_config(scenario, variant.controller, seed,
                                       controller_options=variant.options))  # fmt: skip
    if len(configs) != 628:
        raise SystemExit(f"the former protocol should have 628 runs, got {len(configs)}")
    return configs


def _protocol_session(jobs: int) -> None:
    """The 628 runs in this process's campaign; prints one JSON line."""
    from nnpid_cosim.experiments.sweep import run_campaign

    configs = protocol_628()
    folder = Path(tempfile.mkdtemp(prefix="bench_628_"))
    try:
        start = time.perf_counter()
        result = run_campaign(configs, folder, jobs=jobs, progress=False)
        wall = time.perf_counter() - start
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    counts = {s: sum(r.status == s for r in result.results) for s in ("ok", "diverged", "failed")}
    print(json.dumps({"wall_s": wall, "runs": len(result.results), **counts,
                      "modes": sorted({r.mode or "?" for r in result.results})}))  # fmt: skip


def _timed(command: list[str], env: dict, cwd: Path) -> tuple[float, str]:
    """Wall time (s) of a fresh process and its stdout; SystemExit when it fails."""
    start = time.perf_counter()
    done = subprocess.run(command, env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    return wall, done.stdout


def _cli() -> list[str]:
    script = Path(sys.executable).parent / "nnpid-cosim"
    return [str(script)] if script.exists() else [sys.executable, "-m", "nnpid_cosim.cli"]


def campaigns(names: list[str], jobs: int, root: Path) -> dict[str, dict]:
    """Time the campaigns ``names`` (module docstring) on ``jobs`` workers; print each."""
    from nnpid_cosim.plants.compiled import cache_dir

    report: dict[str, dict] = {}
    warm = {**os.environ, "NNPID_COSIM_CACHE": str(cache_dir())}
    if "sweep40" in names:
        spec = root / "sweep40.toml"
        spec.write_text(_spec_text("nnpid-ac", 40, 5.0, "auto"))
        _timed(_cli() + ["sweep", str(spec), "--out", str(root / "warmup"), "--jobs",
                         str(jobs), "--no-progress"], warm, root)  # fmt: skip
        wall, _ = _timed(_cli() + ["sweep", str(spec), "--out", str(root / "sweep40"),
                                   "--jobs", str(jobs), "--no-progress"], warm, root)  # fmt: skip
        info = json.loads((root / "sweep40" / "sweep.json").read_text())
        report["sweep40"] = {"process_s": wall, "session_s": info["wall_time_s"],
                             "ran": info["ran"], "ok": info["ok"], "modes": info["modes_run"],
                             "load": _load()}  # fmt: skip
        print(f"sweep of 40 NNPID-AC runs of 5 s, jobs={jobs}, warm: {wall:.2f} s process "
              f"start to summary ({info['wall_time_s']:.2f} s in the session; {info['ok']} ok, "
              f"modes {info['modes_run']}); load {_load()}")  # fmt: skip
    if "protocol628" in names:
        cold = Path(tempfile.mkdtemp(prefix="cold_all_", dir=root))
        for kind in ("cold", "warm"):
            env = {**os.environ, "NNPID_COSIM_CACHE": str(cold)}
            command = [sys.executable, __file__, "--protocol-session", str(jobs)]
            wall, out = _timed(command, env, root)
            info = json.loads(out.strip().splitlines()[-1])
            report[f"protocol628 {kind}"] = {"process_s": wall, **info, "load": _load()}
            print(f"former reproduce protocol, {info['runs']} runs of 5 s, jobs={jobs}, {kind} "
                  f"cache: {wall:.1f} s process, {info['wall_s']:.1f} s campaign ({info['ok']} "
                  f"ok, {info['diverged']} diverged, {info['failed']} failed; modes "
                  f"{info['modes']}); load {_load()}")  # fmt: skip
    if "reproduce" in names:
        out = root / "reproduce"
        wall, _ = _timed(_cli() + ["reproduce", "--out", str(out), "--jobs", str(jobs)], warm,
                         root)  # fmt: skip
        run = json.loads((out / "run.json").read_text())
        runs = len(run.get("runs", [])) + len(run.get("variant_runs", []))
        report["reproduce"] = {"process_s": wall, "runs": runs, "load": _load(),
                               "total_wall_time_s": run.get("total_wall_time_s")}  # fmt: skip
        print(f"default reproduce, jobs={jobs}, warm cache: {wall:.1f} s process "
              f"({run.get('total_wall_time_s')} s total_wall_time_s in run.json, runs: "
              f"{runs}); load {_load()}")  # fmt: skip
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=40, help="runs per sweep (default 40)")
    parser.add_argument("--t-end", type=float, default=5.0, help="simulated s per run (5.0)")
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2], help="engines (1 2)")
    parser.add_argument("--controllers", nargs="+", default=["pid", "nnpid-ac"])
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    parser.add_argument(
        "--campaigns",
        nargs="*",
        default=None,
        choices=["sweep40", "protocol628", "reproduce"],
        help="time the campaigns instead (all three when none is named)",
    )
    parser.add_argument("--session", nargs=3, metavar=("CONTROLLER", "MODE", "JOBS"),
                        help=argparse.SUPPRESS)  # fmt: skip
    parser.add_argument("--protocol-session", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.session:
        controller, mode, jobs = args.session
        _session(controller, args.runs, args.t_end, mode, int(jobs))
        return 0
    if args.protocol_session:
        _protocol_session(args.protocol_session)
        return 0
    if args.campaigns is not None:
        print(f"machine: {machine_description()}")
        print("load average at the start (1, 5, 15 min): " + _load())
        root = Path(tempfile.mkdtemp(prefix="bench_campaigns_"))
        try:
            names = args.campaigns or ["sweep40", "protocol628", "reproduce"]
            report = campaigns(names, max(args.jobs), root)
        finally:
            shutil.rmtree(root, ignore_errors=True)
        print("load average at the end (1, 5, 15 min): " + _load())
        if args.json:
            args.json.write_text(json.dumps({"machine": machine_description(), **report},
                                            indent=2))  # fmt: skip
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
