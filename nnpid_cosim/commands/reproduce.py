"""``nnpid-cosim reproduce``: the command line of the reproduction of the paper's experiments.

The arguments, the printed summary and the exit status; the runs and the outputs are
:mod:`nnpid_cosim.experiments.reproduction` (see there for what is run, resume, Ctrl-C and
the run modes). Exit status 0, 1 if any run failed, 2 for bad input (nothing run), 130 if
the campaign or the writing of the outputs was interrupted (the finished runs are kept).

Outputs (:mod:`nnpid_cosim.experiments.report`): metrics.csv, table1.md (medians with bootstrap
95 % intervals), comparisons.csv, claims.md, figures (PNG and PDF), report.md, run.json.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..constants import DURATION, RUN_MODES
from ..errors import accepted_text, check_range
from ..experiments.reproduction import (
    DEFAULT_SEEDS,
    FIRST_SEED,
    QUICK_DURATION,
    OutputsInterrupted,
    _interrupted_message,  # noqa: F401 - importable from here, its home before
    _snapshot,  # noqa: F401 - importable from here, its home before
    plan_runs,
    plan_variant_runs,
    reproduce,
    seed_independent,
)
from ..run_status import RunStatus
from . import UsageError

__all__ = [
    "OutputsInterrupted",
    "add_arguments",
    "run",
    "reproduce",
    "plan_runs",
    "plan_variant_runs",
    "seed_independent",
]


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
        "change inside), the first tuning replicate of each setting",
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
        raise UsageError(f"unknown {what} {', '.join(unknown) or '(none)'}; "
                         + accepted_text(accepted))  # fmt: skip
    return chosen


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

    if args.seeds is not None:
        n_seeds = args.seeds
    else:
        n_seeds = 1 if args.quick else DEFAULT_SEEDS
    check_range("--seeds", n_seeds, low=1, error=UsageError)
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    check_range("--jobs", jobs, low=1, error=UsageError)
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
    failed = [r for r in runs if r["status"] == RunStatus.FAILED]
    diverged = [r for r in runs if r["status"] == RunStatus.DIVERGED]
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
