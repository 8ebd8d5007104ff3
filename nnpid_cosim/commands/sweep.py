"""Run a sweep: every combination of controllers, scenarios, seeds and conditions in a spec.

SPEC.toml names the controllers, scenarios and seeds, and the grid or random ranges to vary
(payload, disturbance amplitude and instant, sensor noise, controller settings); every
combination is one run with the metrics of reproduce (per joint). Finished runs go to
a Parquet store in --out as they finish; after an interruption, rerun with --resume to do
only the missing runs. At the end: summary.md and summary.csv (median, 5th and 95th
percentile and worst case of each metric per controller and condition) and figures/.
Runs go to a local process pool (--jobs) or to a Dask cluster (--scheduler). --mode
accelerated (or ``[run] mode`` in the spec) runs each closed loop as one compiled C loop:
the same results, compiled once per loop structure (10-20 s of gcc, cached on disk). Exit status
1 when a run failed or runs are missing, 130 when interrupted (finished runs are kept).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..constants import RUN_MODES

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``nnpid-cosim sweep``."""
    parser.add_argument(
        "spec", metavar="SPEC.toml", help="the sweep spec (see examples/sweep_*.toml)"
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    engine = parser.add_mutually_exclusive_group()
    engine.add_argument(
        "--jobs", type=int, default=None, metavar="N",
        help="local worker processes (default: all cores; 1 runs in this process)",
    )  # fmt: skip
    engine.add_argument(
        "--scheduler", default=None, metavar="ADDRESS",
        help="run on an existing Dask cluster, e.g. tcp://10.0.0.5:8786 (workers need this "
        "package installed; start them with --nthreads 1)",
    )  # fmt: skip
    parser.add_argument(
        "--resume", action="store_true",
        help="continue the sweep in DIR: run only the runs not stored yet",
    )  # fmt: skip
    parser.add_argument(
        "--dry-run", action="store_true",
        help="check the spec, print the number of runs and what varies, run nothing",
    )  # fmt: skip
    parser.add_argument(
        "--flush-seconds", type=float, default=5.0, metavar="S",
        help="write finished runs to the store at least every S seconds (default 5)",
    )  # fmt: skip
    parser.add_argument(
        "--mode", choices=RUN_MODES, default=None,
        help="run every closed loop in this mode, overriding the spec's [run] mode (default "
        "auto: accelerated when it can): normal (the Python master) or accelerated (one "
        "compiled C loop per run, the same results; compiled once per structure)",
    )  # fmt: skip
    parser.add_argument("--no-progress", action="store_true", help="no progress on stderr")


#: a dry run lists the exact count (expanding the spec: about 0.3-0.8 ms per run) up to
#: this many runs; above it, the count computed from the spec's sizes (an upper bound), so
#: that it answers within about 2 s (benchmarks/bench_dry_run.py)
DRY_RUN_EXPAND_LIMIT = 2_000


def _dry_run_counts(spec) -> tuple[dict[str, int], bool]:  # noqa: ANN001 - SweepSpec
    """Runs per controller, and whether they are exact (else: at most)."""
    from collections import Counter

    from nnpid_cosim.experiments.sweep.expand import check_campaign_size, iter_configs

    if check_campaign_size(spec) > DRY_RUN_EXPAND_LIMIT:
        from nnpid_cosim.experiments.sweep.expand import campaign_size

        return campaign_size(spec), False
    return Counter(c.controller for c in iter_configs(spec)), True


def _plan(spec, per: dict[str, int], exact: bool = True) -> str:  # noqa: ANN001 - SweepSpec
    shared = [f"{len(v)} {k}" for k, v in spec.grid.items() if "." not in k]
    total = sum(per.values())
    count = f"{total} runs" if exact else f"at most {total:,} runs (counted from the spec)"
    lines = [
        f"sweep {spec.name}: {count} ("
        + ", ".join(f"{c}: {per[c]}" for c in spec.controllers) + ")",
        f"  each controller: {len(spec.scenarios)} scenario(s) x {len(spec.seeds)} seed(s)"
        + "".join(f" x {g}" for g in shared)
        + (f" x {spec.samples} random draws" if spec.random else "")
        + "".join(f"; {k.split('.')[0]} also x {len(v)} {k}" for k, v in spec.grid.items()
                  if "." in k),
        f"  {spec.plant} plant, {spec.t_end:g} s per run, {spec.mode} mode; scenarios: "
        + ", ".join(spec.scenarios),
    ]  # fmt: skip
    for var, values in spec.grid.items():
        lines.append(f"  grid   {spec.variable_label(var)}: {list(values)}")
    for var, (dist, params) in spec.random.items():
        lines.append(f"  random {spec.variable_label(var)}: {dist} {list(params)}")
    for var, value in spec.fixed.items():
        lines.append(f"  fixed  {spec.variable_label(var)} = {value}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``nnpid-cosim sweep``."""
    from . import UsageError

    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    if not args.flush_seconds > 0:
        raise UsageError(f"--flush-seconds must be > 0, got {args.flush_seconds}")
    local = args.scheduler is None and (args.jobs or os.cpu_count() or 1) > 1
    if local and not args.dry_run and Path(args.spec).is_file():
        # the workers' fork server imports the simulation code (and matplotlib: the workers
        # draw the summary's figures) while this process imports the sweep and reads the
        # spec (started only when local workers may run; a spec that does not parse leaves
        # it to end on its own once this process has exited)
        from nnpid_cosim.experiments import fork_server

        fork_server.start(figures=True)
    from nnpid_cosim.experiments.sweep import SpecError, SweepError, load_spec, run_sweep

    try:
        spec = load_spec(args.spec)
    except SpecError as exc:
        raise UsageError(str(exc)) from None
    if args.mode is not None and args.mode != spec.mode:
        from dataclasses import replace

        from nnpid_cosim.experiments.sweep.spec import mode_problem

        problem = mode_problem(args.mode, spec.plant)
        if problem:
            raise UsageError(f"--mode {args.mode}: {problem}")
        spec = replace(spec, mode=args.mode)
    if args.dry_run:
        try:
            print(_plan(spec, *_dry_run_counts(spec)))
        except SweepError as exc:
            raise UsageError(str(exc)) from None
        return 0
    out = Path(args.out)
    try:
        result = run_sweep(
            spec, out, jobs=args.jobs or os.cpu_count() or 1, scheduler=args.scheduler,
            resume=args.resume, progress=not args.no_progress, flush_seconds=args.flush_seconds,
        )  # fmt: skip
    except SweepError as exc:
        raise UsageError(str(exc)) from None
    n_failed, n_diverged = len(result.failures), len(result.diverged)
    print(
        f"{len(result.configs)} runs in the spec: {result.skipped} already done, "
        f"{len(result.results)} run now ({n_diverged} diverged, {n_failed} failed) in "
        f"{result.wall_time_s:.1f} s on {result.engine}"
    )
    for failure in result.failures[:10]:
        print(f"  FAILED {failure.config.label()}: {failure.error}", file=sys.stderr)
    if n_failed > 10:
        print(f"  ... and {n_failed - 10} more (summary.md lists them)", file=sys.stderr)
    if result.lost:
        print(f"{len(result.lost)} runs were lost by the cluster; rerun with --resume",
              file=sys.stderr)  # fmt: skip
    if result.files:
        print(f"results in {out}/ (results/*.parquet, summary.md, summary.csv, figures/)")
    if result.interrupted:
        print("interrupted: finished runs are stored; rerun with --resume", file=sys.stderr)
        return 130
    return 0 if result.complete else 1
