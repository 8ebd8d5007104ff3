"""Run the paper's experiments and write metrics, Table 1, comparisons, claims, figures, report.

A preset of the campaign pipeline that ``sweep`` runs on
(nnpid_cosim.experiments.sweep.run_campaign):
the same runs, store (DIR/results/*.parquet), progress, traces and resume.

By default every scenario of the paper (no-load, disturbance, max-load, sensor-noise) and
every task (small-step, point-to-point, sine-tracking, payload-change) with every registered
controller on the 20 evaluation seeds 100-119 (:data:`~nnpid_cosim.constants.EVALUATION_SEEDS`),
on the analytical plant or the FMU. A controller whose initial state does not depend on the
seed (the fixed-gain PIDs; NNPID, which starts from the PID's gains) on a scenario without
measurement noise gives the same run on every seed: it runs once (seed 100) and is compared
by that single value (:func:`seed_independent`).
Beside them the claim variants of :mod:`nnpid_cosim.experiments.ablations` (NNPID-AC with the
third-degree rule, for the rule claim) run into DIR/ablations/; ``--ablations`` adds every
variant there. Finished runs are written as they finish; ``--resume`` skips them after an
interruption (Ctrl-C lets the runs in progress finish; a second Ctrl-C abandons them). A
diverged run is kept, marked ``diverged`` in metrics.csv and reported with its time; a failed
run is listed in failures.json. Exit status 1 if any run failed, 130 if the campaign was
interrupted (as ``sweep``; the finished runs are still written).

After the runs, Ctrl-C (while the physical-limit problems are solved or the outputs are
written) stops at once with one line naming what was being done and what was already
written, exit status 130 (:class:`OutputsInterrupted`). Every output file is written
atomically, complete or not at all; report.md and run.json, the last ones, are removed when
this phase starts, so an interrupted folder has neither. The runs are all in the store:
``--resume`` writes the outputs without running them again.

``--mode`` (default ``auto``: accelerated on the analytical plant, normal on the FMU):
``accelerated`` runs every closed loop as one compiled C loop (the same results, bit for bit;
gcc compiles each diagram structure's small fused loop once, under a second, cached after;
the plant's and the laws' own libraries are shared with the normal mode; analytical plant
only), ``normal`` runs the Python master.

Outputs (:mod:`nnpid_cosim.experiments.report`): metrics.csv, table1.md (medians with bootstrap
95 % intervals), comparisons.csv, claims.md, figures (PNG and PDF), report.md, run.json.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..constants import DURATION, EVALUATION_SEEDS, RUN_MODES, STEP
from . import UsageError
from .run_record import controller_settings as _controller_settings
from .run_record import event_times as _event_times
from .run_record import json_default as _json_default
from .run_record import load_average as _load_average
from .run_record import run_record as _run_record
from .run_record import scenario_info as _scenario_info
from .run_record import variant_settings as _variant_settings
from .run_record import versions as _versions

if TYPE_CHECKING:
    from nnpid_cosim.experiments.sweep.interrupt import OutputsInterruptGuard

__all__ = [
    "OutputsInterrupted",
    "add_arguments",
    "run",
    "reproduce",
    "plan_runs",
    "plan_variant_runs",
    "seed_independent",
]

#: Seeds of a default run: all evaluation seeds (100-119).
DEFAULT_SEEDS = len(EVALUATION_SEEDS)
FIRST_SEED = EVALUATION_SEEDS[0]

#: Duration of a run with --quick (s): long enough that the disturbance pulse (2 s) and the
#: payload change (2.5 s) happen inside it, with time to recover.
QUICK_DURATION = 3.0


class OutputsInterrupted(KeyboardInterrupt):
    """Ctrl-C after the runs, while ``reproduce`` solved the physical-limit problems or
    wrote its outputs.

    A KeyboardInterrupt, so code that stops on Ctrl-C still does. ``message`` is the one
    line the command prints: what was interrupted, what was written, how to finish.
    """

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


def _snapshot(out: Path) -> dict[str, tuple[int, int]]:
    """Output file (name relative to ``out``) -> (inode, mtime in ns): the outputs of
    ``reproduce`` (top level, figures/, ablations/), not the store, traces or failures."""
    found = {}
    for folder in (out, out / "figures", out / "ablations"):
        if folder.is_dir():
            for path in folder.iterdir():
                if path.is_file() and not path.name.startswith("."):
                    st = path.stat()
                    found[path.relative_to(out).as_posix()] = (st.st_ino, st.st_mtime_ns)
    return found


def _interrupted_message(
    out: Path, stage: str, before: dict[str, tuple[int, int]], runs_complete: bool
) -> str:
    """The line printed after Ctrl-C during the outputs (see :class:`OutputsInterrupted`):
    the files written (replaced or new since ``before``) and how to finish."""
    after = _snapshot(out)
    written = sorted(n for n, key in after.items() if before.get(n) != key)
    names = [n for n in written if not n.startswith("figures/")]
    n_figures = len(written) - len(names)
    if n_figures:
        names.append(f"{n_figures} file(s) in figures/")
    missing = ", ".join(n for n in ("report.md", "run.json") if n not in written)
    done = f"written: {', '.join(names)} (not {missing})" if names else "nothing written yet"
    if runs_complete:
        finish = ("every run is in the store: rerun with --resume to write the outputs "
                  "without running again")  # fmt: skip
    else:
        finish = ("the finished runs are in the store: rerun with --resume to run the "
                  "others and write the outputs")  # fmt: skip
    return f"interrupted while {stage}: {done}; {finish}"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``nnpid-cosim reproduce``."""
    parser.add_argument("--out", default="results", help="output folder (default: results)")
    parser.add_argument(
        "--plant", choices=("analytical", "fmu"), default="analytical",
        help="the CasADi plant (default) or the RobotArm4 FMU (built on demand)",
    )  # fmt: skip
    parser.add_argument(
        "--seeds", type=int, default=None,
        help=f"number of seeds, from {FIRST_SEED} (default {DEFAULT_SEEDS}, the full protocol)",
    )  # fmt: skip
    parser.add_argument(
        "--jobs", type=int, default=None, help="worker processes (default: all cores)"
    )
    parser.add_argument(
        "--quick", action="store_true",
        help=f"smoke test: one seed, {QUICK_DURATION:g} s per run (the pulse and the payload "
        "change inside)",
    )  # fmt: skip
    parser.add_argument(
        "--scenarios", default=None, help="comma-separated subset of the scenarios and tasks"
    )
    parser.add_argument(
        "--ablations", action="store_true",
        help="also run every registered NNPID-AC variant (rule, lookahead, Kd projection, "
        "paper-literal) into OUT/ablations/",
    )  # fmt: skip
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
    parser.add_argument(
        "--tuning-record", default=None, metavar="FILE",
        help="a tuning record (the settings x replicates JSON of tune) to evaluate instead of "
        "the registered one",
    )  # fmt: skip
    parser.add_argument(
        "--mode", choices=RUN_MODES, default="auto",
        help="run mode of every run: auto (default: accelerated on the analytical plant, "
        "normal on the FMU), normal (the Python master) or accelerated (each diagram "
        "compiled to one C loop: the same results; under a second of gcc per diagram "
        "structure the first time, cached after; analytical plant only)",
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


def seed_independent(controller: str, scenario: str) -> bool:
    """Whether a run of ``controller`` on ``scenario`` is the same on every seed.

    A controller's seed draws only its initial state (``JointController``: a run is a pure
    function of its seed), and a scenario's seed only its measurement noise. So a run does
    not depend on the seed when the scenario has no noise and the controller's initial state
    is the same for different seeds: the fixed-gain PIDs, and NNPID with its PID warm start.
    """
    from nnpid_cosim.experiments.scenarios import get_scenario

    return get_scenario(scenario).noise_sigma_deg == 0.0 and _same_initial_state(controller)


@functools.cache
def _same_initial_state(controller: str) -> bool:
    from ..controllers import make_controller

    states = [make_controller(controller, seed=s).state for s in EVALUATION_SEEDS[:3]]
    first = states[0]
    return all(
        set(other) == set(first)
        and all(np.array_equal(np.asarray(first[k]), np.asarray(other[k])) for k in first)
        for other in states[1:]
    )


def plan_runs(
    scenarios: list[str], controllers: list[str], seeds: list[int], **config: Any
) -> list[Any]:
    """The runs of the campaign: each scenario x controller x seed, a seed-independent
    controller (:func:`seed_independent`) on the first seed only."""
    from nnpid_cosim.experiments.sweep import make_config

    return [
        make_config(s, c, seed, **config)
        for s in scenarios
        for c in controllers
        for seed in (seeds[:1] if seed_independent(c, s) else seeds)
    ]


def plan_variant_runs(
    variants: list[str], scenarios: list[str], seeds: list[int], **config: Any
) -> tuple[list[Any], dict[str, str]]:
    """The runs of the variants (:mod:`nnpid_cosim.experiments.ablations`) and run id -> variant
    name."""
    from nnpid_cosim.experiments.ablations import VARIANTS
    from nnpid_cosim.experiments.sweep import make_config

    configs, names = [], {}
    for name in variants:
        variant = VARIANTS[name]
        for s in scenarios:
            for seed in seeds:
                c = make_config(s, variant.controller, seed,
                                controller_options=variant.options, **config)  # fmt: skip
                configs.append(c)
                names[c.run_id] = name
    return configs, names


def reproduce(out: Path, **options: Any) -> tuple[dict[str, Any], int]:
    """Run the campaign and write every output under the folder lock of ``out``; returns
    (run.json content, exit status).

    The lock (``out/.sweep.lock``, :func:`~nnpid_cosim.experiments.sweep.folder_lock`) is
    held from the first run to the last output, so a second ``reproduce`` into the same
    folder is refused (SweepError naming the process) instead of mixing its runs and
    outputs with this one's. ``options`` are those of :func:`_reproduce_locked`.
    """
    from nnpid_cosim.experiments.sweep.campaign import folder_lock

    out.mkdir(parents=True, exist_ok=True)
    with folder_lock(out):
        return _reproduce_locked(out, **options)


def _reproduce_locked(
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
    quick: bool = False,
    ablations: bool = False,
    progress: bool = True,
    mode: str = "auto",
    tuning_record: Path | None = None,
) -> tuple[dict[str, Any], int]:
    """Run the campaign and write every output; returns (run.json content, exit status).

    Without ``resume`` the results of an earlier campaign in ``out`` are replaced. ``mode``
    is the run mode of every run (:data:`~nnpid_cosim.diagram.core.RUN_MODES`).
    ``tuning_record`` is the tuning record whose settings and replicates are evaluated
    (default the package's registered ``data/tuning.json``).
    """
    from nnpid_cosim.experiments.ablations import (
        ABLATION_SCENARIOS,
        ABLATION_VARIANTS,
        CLAIM_SCENARIOS,
        CLAIM_VARIANTS,
    )
    from nnpid_cosim.experiments.report import write_outputs
    from nnpid_cosim.experiments.scenarios import get_scenario
    from nnpid_cosim.experiments.settings_runs import run_pair_campaigns
    from nnpid_cosim.experiments.sweep import run_campaign
    from nnpid_cosim.experiments.sweep.interrupt import OutputsInterruptGuard

    from ..analysis.atomic import atomic_write_text
    from ..plants import ArmPlant

    started = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    fmu_path = None
    if plant == "fmu":
        from ..fmus import ensure_fmu

        fmu_path = str(ensure_fmu())
    else:
        ArmPlant()  # compile (or load) the plant's C once, before the workers start

    common: dict[str, Any] = {"plant": plant, "t_end": t_end, "fmu_path": fmu_path,
                              "mode": mode}  # fmt: skip
    configs = plan_runs(scenarios, controllers, seeds, **common)
    campaign = run_campaign(configs, out, jobs=jobs, resume=resume, replace=True,
                            progress=progress)  # fmt: skip

    variant_names = list(ABLATION_VARIANTS if ablations else CLAIM_VARIANTS)
    variant_scenarios = [s for s in (ABLATION_SCENARIOS if ablations else CLAIM_SCENARIOS)
                         if s in scenarios]  # fmt: skip
    variant_configs, variant_of = [], {}
    variants = None
    if "nnpid-ac" in controllers and variant_scenarios and not campaign.interrupted:
        variant_configs, variant_of = plan_variant_runs(
            variant_names, variant_scenarios, seeds, **common
        )
        variants = run_campaign(variant_configs, out / "ablations", jobs=jobs, resume=resume,
                                replace=True, traces="run_id", csv_views=False,
                                progress=progress)  # fmt: skip

    pairs, pair_campaigns = run_pair_campaigns(out, controllers, scenarios, seeds, common, jobs,
                                               resume, progress, campaign.interrupted,
                                               seed_independent, tuning_record)  # fmt: skip
    interrupted = campaign.interrupted or bool(variants and variants.interrupted)
    interrupted = interrupted or any(c.interrupted for c in pair_campaigns)
    failures = campaign.failures + (variants.failures if variants else [])
    failures += [f for c in pair_campaigns for f in c.failures]
    # the outputs: Ctrl-C stops at once; run.json and report.md, written last, go first
    (out / "run.json").unlink(missing_ok=True)
    (out / "report.md").unlink(missing_ok=True)
    before = _snapshot(out)
    stage = "solving the physical-limit problems"
    with OutputsInterruptGuard() as sigint:
        try:
            t_min: dict[str, float] = {}
            if physical_limit and not campaign.interrupted:
                t_min = _physical_limits(scenarios, sigint)
            stage = "writing the outputs"
            files = write_outputs(
                out, configs=configs, variant_configs=variant_configs, variant_of=variant_of,
                seeds=seeds, scenarios=scenarios, t_min=t_min or None,
                event_times=_event_times(scenarios), plant=plant,
                fmu_path=fmu_path, t_end=t_end, pairs=pairs,
            )  # fmt: skip
            run_info = {
                "command": "nnpid-cosim reproduce",
                "versions": _versions(),
                "machine": {
                    "platform": platform.platform(),
                    "cpus": os.cpu_count(),
                    "load_average_1_5_15_min": _load_average(),
                },  # fmt: skip
                "plant": plant,
                "mode": mode,
                "fmu": fmu_path,
                "scenarios": {n: _scenario_info(get_scenario(n)) for n in scenarios},
                "controllers": controllers,
                "controller_settings": _controller_settings(controllers),
                "variants": _variant_settings(variant_names if variant_configs else []),
                "tuning_record": str(tuning_record) if tuning_record else "registered",
                "settings_replicates": [
                    {
                        "setting": p.setting,
                        "replicate": p.replicate,
                        "legacy": p.legacy,
                        "options": p.options,
                        "from_main_campaign": sorted(p.from_main),
                        "runs": len(cfgs),
                    }
                    for p, cfgs, _ in pairs
                ],  # fmt: skip
                "seeds": seeds,
                "seed_independent_runs": sorted(
                    {
                        f"{c.scenario}/{c.controller}"
                        for c in configs
                        if seed_independent(c.controller, c.scenario)
                    }
                ),
                "quick": quick,
                "t_end_s": t_end,
                "step_s": STEP,
                "jobs": jobs,
                "t_min_s": t_min,
                "runs": [_run_record(r) for r in campaign.results],
                "variant_runs": [
                    _run_record(r, variant_of) for r in (variants.results if variants else [])
                ]
                + [
                    _run_record(r, names)
                    for (_, _, names), c in zip(pairs, pair_campaigns, strict=True)
                    for r in c.results
                ],  # fmt: skip
                "skipped_on_resume": campaign.skipped
                + (variants.skipped if variants else 0)
                + sum(c.skipped for c in pair_campaigns),
                "interrupted": interrupted,
                "files": {k: str(v) for k, v in files.items()},
                "total_wall_time_s": round(time.perf_counter() - started, 2),
            }
            atomic_write_text(
                out / "run.json", json.dumps(run_info, indent=2, default=_json_default)
            )
            if sigint.requested:  # a Ctrl-C swallowed on the way
                raise KeyboardInterrupt
        except KeyboardInterrupt:
            message = _interrupted_message(out, stage, before, not (interrupted or failures))
            raise OutputsInterrupted(message) from None
    status = 130 if interrupted else 1 if failures else 0
    return run_info, status


def _physical_limits(scenarios: list[str], sigint: OutputsInterruptGuard) -> dict[str, float]:
    """scenario -> T_min (s) of each step from rest to rest (NaN where IPOPT failed)."""
    from nnpid_cosim.experiments.scenarios import get_scenario

    from ..analysis.physical_limit import minimum_time
    from ..plants import ArmParameters

    t_min: dict[str, float] = {}
    solved: dict[tuple, float] = {}
    for name in scenarios:
        scenario = get_scenario(name)
        if scenario.reference is not None or scenario.payload_change is not None:
            continue  # not a step from rest to rest: no minimum move time
        try:
            key = (scenario.q0, scenario.q_ref, scenario.payload, scenario.plant_parameters)
            if key in solved:  # the same move of the same plant (sensor-spike: no-load's)
                t_min[name] = solved[key]
                continue
            params = ArmParameters(**dict(scenario.plant_parameters), payload=scenario.payload)
            t_min[name] = solved[key] = float(
                minimum_time(np.array(scenario.q0), np.array(scenario.q_ref), params).t_min
            )  # fmt: skip
        except Exception as exc:  # noqa: BLE001 - report, keep the other outputs
            if sigint.requested:  # IPOPT caught the Ctrl-C and reported a failed solve
                raise KeyboardInterrupt from None
            print(f"physical limit of {name} failed: {exc}", file=sys.stderr)
            t_min[name] = float("nan")
    return t_min


def _record_path(text: str | None) -> Path | None:
    """``--tuning-record``: an existing readable record, else a usage error naming it."""
    if text is None:
        return None
    path = Path(text)
    try:
        from nnpid_cosim.experiments.tuning.replicates import load_replicates

        load_replicates(path)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise UsageError(f"--tuning-record {text}: not a readable tuning record ({exc})") from None
    return path


def run(args: argparse.Namespace) -> int:
    """Entry point of ``nnpid-cosim reproduce``."""
    from nnpid_cosim.experiments.scenarios import SCENARIOS
    from nnpid_cosim.experiments.tasks import TASKS

    from ..controllers import CONTROLLERS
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
    if args.mode != "normal":
        from nnpid_cosim.experiments.sweep.spec import mode_problem

        problem = mode_problem(args.mode, args.plant)
        if problem:
            raise UsageError(f"--mode {args.mode}: {problem}")
    scenarios = _subset(args.scenarios, list(SCENARIOS) + list(TASKS), "scenario(s)")
    controllers = _subset(args.controllers, list(CONTROLLERS), "controller(s)")
    out = Path(args.out)
    try:
        info, status = reproduce(
            out, plant=args.plant, seeds=list(range(FIRST_SEED, FIRST_SEED + n_seeds)),
            t_end=QUICK_DURATION if args.quick else DURATION, jobs=jobs, scenarios=scenarios,
            controllers=controllers, resume=args.resume, physical_limit=not args.no_limit,
            quick=args.quick, ablations=args.ablations, mode=args.mode,
            tuning_record=_record_path(args.tuning_record),
        )  # fmt: skip
    except OutputsInterrupted as exc:
        print(f"nnpid-cosim reproduce: {exc.message}", file=sys.stderr)
        return 130
    runs = info["runs"] + info["variant_runs"]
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
    table1 = out / "table1.md"
    if table1.exists():
        from ..analysis.tables import table1_markdown

        print()
        print(table1_markdown(out / "metrics.csv", t_min=info["t_min_s"] or None))
    print(f"results in {out}/: report.md (start there), table1.md, comparisons.csv, claims.md, "
          "figures/, metrics.csv, traces/, run.json; the store in results/")  # fmt: skip
    return status
