"""Run the paper's experiments and write metrics, Table 1, figures, traces and run.json.

A preset of the campaign pipeline that ``sweep`` runs on (nnpid_cosim.sweep.run_campaign):
the same runs, store (DIR/results/*.parquet), progress, traces and resume.

Every scenario (no-load, disturbance, max-load, sensor-noise) with every registered
controller (pid, pid-tuned, nnpid, ckf-nnpid, nnpid-ac, nnpid-ac-stroud), seeds 100-104
by default (``--seeds 20`` for the full protocol, 100-119), on the analytical plant or the
FMU. Finished runs are written as they finish; ``--resume`` skips them after an
interruption (Ctrl-C lets the runs in progress finish; a second Ctrl-C abandons them). A
diverged run is kept, marked ``diverged`` in metrics.csv and reported with its time; a failed
run is listed in failures.json. Exit status 1 if any run failed or the campaign was
interrupted (the other runs are still written).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from ..constants import DURATION, EVALUATION_SEEDS, STEP
from . import UsageError

__all__ = ["add_arguments", "run", "reproduce"]

DEFAULT_SEEDS = 5
FIRST_SEED = EVALUATION_SEEDS[0]

#: Duration of a run with --quick (s).
QUICK_DURATION = 2.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``nnpid-cosim reproduce``."""
    parser.add_argument("--out", default="results", help="output folder (default: results)")
    parser.add_argument(
        "--plant", choices=("analytical", "fmu"), default="analytical",
        help="the CasADi plant (default) or the RobotArm4 FMU (built on demand)",
    )  # fmt: skip
    parser.add_argument(
        "--seeds", type=int, default=None,
        help=f"number of seeds, from {FIRST_SEED} (default {DEFAULT_SEEDS}; 20 = full protocol)",
    )  # fmt: skip
    parser.add_argument(
        "--jobs", type=int, default=None, help="worker processes (default: all cores)"
    )
    parser.add_argument("--quick", action="store_true", help="smoke test: one seed, 2 s per run")
    parser.add_argument("--scenarios", default=None, help="comma-separated subset of the scenarios")
    parser.add_argument(
        "--controllers", default=None, help="comma-separated subset of the controllers"
    )
    parser.add_argument(
        "--resume", action="store_true", help="skip the runs already complete in --out"
    )
    parser.add_argument(
        "--no-limit", action="store_true",
        help="skip the physical-limit optimal control problems (T_min)",
    )  # fmt: skip


def _subset(text: str | None, accepted: list[str], what: str) -> list[str]:
    if text is None:
        return list(accepted)
    chosen = [t.strip() for t in text.split(",") if t.strip()]
    unknown = [c for c in chosen if c not in accepted]
    if unknown or not chosen:
        raise UsageError(f"unknown {what} {', '.join(unknown) or '(none)'}; accepted: "
                         f"{', '.join(accepted)}")  # fmt: skip
    return chosen


def _versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for package in ("nnpid-cosim", "numpy", "scipy", "casadi", "control", "fmpy", "matplotlib"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return versions


def reproduce(
    out: Path,
    *,
    plant: str = "analytical",
    seeds: list[int],
    t_end: float,
    jobs: int,
    scenarios: list[str],
    controllers: list[str],
    resume: bool = False,
    physical_limit: bool = True,
) -> tuple[dict[str, Any], int]:
    """Run the campaign and write every output; returns (run.json content, exit status).

    Without ``resume`` the results of an earlier campaign in ``out`` are replaced.
    """
    from ..analysis.figures import save_scenario_figures
    from ..analysis.tables import build_table1
    from ..plants import ArmParameters, ArmPlant
    from ..scenarios import SCENARIOS
    from ..sweep import make_config, run_campaign, trace_path
    from ..traces import read_trace

    started = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    fmu_path = None
    if plant == "fmu":
        from ..fmus import ensure_fmu

        fmu_path = str(ensure_fmu())
    else:
        ArmPlant()  # compile (or load) the plant's C once, before the workers start

    configs = [
        make_config(s, c, seed, plant=plant, t_end=t_end, fmu_path=fmu_path)
        for s in scenarios for c in controllers for seed in seeds
    ]  # fmt: skip
    campaign = run_campaign(configs, out, jobs=jobs, resume=resume, replace=True)

    t_min: dict[str, float] = {}
    if physical_limit and not campaign.interrupted:
        from ..analysis.physical_limit import minimum_time

        for name in scenarios:
            scenario = SCENARIOS[name]
            try:
                t_min[name] = float(
                    minimum_time(np.array(scenario.q0), np.array(scenario.q_ref),
                                 ArmParameters(payload=scenario.payload)).t_min
                )  # fmt: skip
            except Exception as exc:  # noqa: BLE001 - report, keep the other outputs
                print(f"physical limit of {name} failed: {exc}", file=sys.stderr)
                t_min[name] = float("nan")

    metrics_csv = out / "metrics.csv"
    build_table1(metrics_csv, out / "table1.md", t_min=t_min or None)
    figure_seed = seeds[0]
    for name in scenarios:
        traces = {}
        for config in configs:
            if (config.scenario, config.seed) != (name, figure_seed):
                continue
            path = trace_path(out, config)
            if path.exists():
                trace = read_trace(path)
                traces[config.controller] = {k: trace[k] for k in ("t", "r", "q")}
        if traces:
            dist = SCENARIOS[name].disturbance
            save_scenario_figures(
                traces, out, scenario=name, disturbance_time=None if dist is None else dist.start
            )

    run_info = {
        "command": "nnpid-cosim reproduce",
        "versions": _versions(),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
        "plant": plant,
        "fmu": fmu_path,
        "scenarios": {n: _scenario_info(SCENARIOS[n]) for n in scenarios},
        "controllers": controllers,
        "controller_settings": _controller_settings(controllers),
        "seeds": seeds,
        "t_end_s": t_end,
        "step_s": STEP,
        "jobs": jobs,
        "t_min_s": t_min,
        "runs": [
            {
                "scenario": r.config.scenario,
                "controller": r.config.controller,
                "seed": r.config.seed,
                "run_id": r.config.run_id,
                "wall_time_s": round(r.wall_time_s, 3),
                "diverged": r.diverged,
                "failed": r.failed,
                "error": r.error,
            }
            for r in campaign.results
        ],  # fmt: skip
        "skipped_on_resume": campaign.skipped,
        "interrupted": campaign.interrupted,
        "total_wall_time_s": round(time.perf_counter() - started, 2),
    }
    (out / "run.json").write_text(json.dumps(run_info, indent=2, default=_json_default))
    status = 1 if campaign.failures or campaign.interrupted else 0
    return run_info, status


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def _scenario_info(scenario: Any) -> dict[str, Any]:
    return {
        "description": scenario.description,
        "payload_kg": scenario.payload,
        "disturbance": None if scenario.disturbance is None else vars(scenario.disturbance),
        "noise_sigma_deg": scenario.noise_sigma_deg,
        "q0_deg": np.degrees(scenario.q0).round(6).tolist(),
        "q_ref_deg": np.degrees(scenario.q_ref).round(6).tolist(),
    }


def _controller_settings(controllers: list[str]) -> dict[str, Any]:
    from ..controllers import controller_settings

    return {name: controller_settings(name) for name in controllers}


def run(args: argparse.Namespace) -> int:
    """Entry point of ``nnpid-cosim reproduce``."""
    from ..controllers import CONTROLLERS
    from ..scenarios import SCENARIOS
    from . import UsageError

    if args.seeds is not None:
        n_seeds = args.seeds
    else:
        n_seeds = 1 if args.quick else DEFAULT_SEEDS
    if n_seeds < 1:
        raise UsageError(f"--seeds must be >= 1, got {n_seeds}")
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    if jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {jobs}")
    scenarios = _subset(args.scenarios, list(SCENARIOS), "scenario(s)")
    controllers = _subset(args.controllers, list(CONTROLLERS), "controller(s)")
    out = Path(args.out)
    info, status = reproduce(
        out, plant=args.plant, seeds=list(range(FIRST_SEED, FIRST_SEED + n_seeds)),
        t_end=QUICK_DURATION if args.quick else DURATION, jobs=jobs, scenarios=scenarios,
        controllers=controllers, resume=args.resume, physical_limit=not args.no_limit,
    )  # fmt: skip
    runs = info["runs"]
    failed = [r for r in runs if r["failed"]]
    diverged = [r for r in runs if r["diverged"]]
    print(f"{len(runs)} runs in {info['total_wall_time_s']:.0f} s "
          f"({info['skipped_on_resume']} already done), {len(diverged)} diverged, "
          f"{len(failed)} failed")  # fmt: skip
    for r in diverged:
        print(f"  diverged {r['scenario']}/{r['controller']} seed {r['seed']}: {r['error']}",
              file=sys.stderr)  # fmt: skip
    for r in failed:
        print(f"  FAILED {r['scenario']}/{r['controller']} seed {r['seed']}: {r['error']}",
              file=sys.stderr)  # fmt: skip
    if failed:
        print(f"failed runs: {out}/failures.json (errors, partial traces)", file=sys.stderr)
    if info["interrupted"]:
        print("interrupted: finished runs are kept; rerun with --resume", file=sys.stderr)
    print(f"results in {out}/ (metrics.csv, table1.md, *_angles.png, *_errors.png, traces/, "
          "run.json; the store in results/)")  # fmt: skip
    return status
