"""Tune a controller's settings: the same objective, tasks, seeds and budget for every one.

A seeded Optuna TPE search (N trials) over the controller's search space, each trial
evaluated on the tuning tasks (the paper's no-load step and a held-out variant of each new
task, 3 s) with the tuning seeds 0-4; never the evaluation seeds 100-119. Every trial goes to
DIR/<controller>/trials.csv as it finishes, the study to DIR/<controller>/study.sqlite3
(--resume continues it without repeating trials), the record to DIR/<controller>/record.json.
A best setting on a bound widens that bound and the search goes on. --controller all tunes
the four in turn with the same budget; --register stores the records in the package's
data/tuning.json, from which the registered settings are read.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``nnpid-cosim tune``."""
    from nnpid_cosim.experiments.tuning import SEARCH_SPACES

    names = ", ".join(SEARCH_SPACES)
    parser.add_argument("--controller", required=True, metavar="NAME",
                        help=f"one of {names}, or all")  # fmt: skip
    parser.add_argument("--budget", required=True, type=int, metavar="N",
                        help="completed trials (objective evaluations) per controller")  # fmt: skip
    parser.add_argument("--resume", action="store_true",
                        help="continue the study in DIR up to N trials")  # fmt: skip
    parser.add_argument("--jobs", type=int, default=1, metavar="N",
                        help="worker processes for the runs of one trial (default 1)")  # fmt: skip
    parser.add_argument("--out", default="tuning", metavar="DIR",
                        help="output folder (default ./tuning)")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0, metavar="S",
                        help="seed of the sampler (default 0)")  # fmt: skip
    parser.add_argument("--seeds", default=None, metavar="LIST",
                        help="comma-separated tuning seeds (default 0,1,2,3,4)")  # fmt: skip
    parser.add_argument("--register", action="store_true",
                        help="store the records in nnpid_cosim/data/tuning.json")  # fmt: skip


def _seeds(text: str | None) -> tuple[int, ...]:
    from ..cli import UsageError
    from ..constants import TUNING_SEEDS

    if text is None:
        return TUNING_SEEDS
    try:
        return tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError:
        raise UsageError(f"--seeds must be comma-separated integers, got {text!r}") from None


def run(args: argparse.Namespace) -> int:
    """Entry point of ``nnpid-cosim tune``."""
    from nnpid_cosim.experiments.tuning import SEARCH_SPACES, check_seeds, register, tune
    from nnpid_cosim.experiments.tuning.lock import StudyLockedError, study_lock
    from nnpid_cosim.experiments.tuning.tuner import StudyMismatchError

    from ..cli import UsageError

    if args.controller == "all":
        controllers = list(SEARCH_SPACES)
    elif args.controller in SEARCH_SPACES:
        controllers = [args.controller]
    else:
        raise UsageError(f"unknown controller {args.controller!r}; accepted: "
                         f"{', '.join(SEARCH_SPACES)}, all")  # fmt: skip
    if args.budget < 1:
        raise UsageError(f"--budget must be >= 1, got {args.budget}")
    if args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    try:
        seeds = check_seeds(_seeds(args.seeds))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    out = Path(args.out)
    for name in controllers:
        db = out / name / "study.sqlite3"
        if db.exists() and not args.resume:
            raise UsageError(f"{db} exists: pass --resume to continue it, or another --out")
    records = {}
    for name in controllers:
        if args.resume and not (out / name / "study.sqlite3").exists():
            raise UsageError(f"nothing to resume: {out / name / 'study.sqlite3'} does not exist")
        try:
            with study_lock(out, name) as lock:
                if lock.stale:
                    print(f"tune: took over the lock of the study {name} left by process "
                          f"{lock.stale.get('pid')}, which is no longer running",
                          file=sys.stderr)  # fmt: skip
                records[name] = tune(
                    name, args.budget, out, resume=args.resume, jobs=args.jobs, seed=args.seed,
                    seeds=seeds, progress=lambda line: print(line, file=sys.stderr, flush=True),
                )  # fmt: skip
        except StudyLockedError as exc:
            raise UsageError(str(exc)) from None
        except StudyMismatchError as exc:
            raise UsageError(f"{exc} (resume with the same --seed and --seeds)") from None
        r = records[name]
        hits = ", ".join(f"{h['param']} {h['side']} {h['old']:g} -> {h['new']:g}"
                         for h in r["bounds_hit"]) or "none"  # fmt: skip
        print(f"{name}: best F = {r['best_value']:.4f} (trial {r['best_trial']}) "
              f"{r['best_params']}; bounds widened: {hits}")  # fmt: skip
    if args.register:
        print(f"registered: {register(records)}")
    print(f"trials and records in {out}/<controller>/ (trials.csv, record.json, study.sqlite3)")
    return 0
