"""Tune a controller's settings: the same objective, tasks, seeds and budget for every one.

A seeded Optuna TPE search (N trials) over the controller's search space, each trial
evaluated on the tuning tasks (the paper's no-load step and a held-out variant of each new
task, 3 s, and the tuning-seed variants of the max-load and disturbance scenarios) with the
tuning seeds 0-4; never the evaluation seeds 100-119. ``--setting`` chooses the setting
(``paper``: no Kd projection for any learner; ``projected``, the default: the projection for
all three; ``both``), ``--replicates K`` runs K independent studies with the sampler seeds
``--seed`` .. ``--seed + K - 1``. Every trial goes to
DIR/<setting>/replicate-<k>/<controller>/trials.csv as it finishes, the study to
.../study.sqlite3 (--resume continues it without repeating trials), the record to
.../record.json. A best setting on a bound widens that bound and the search goes on.
--controller all tunes every controller in turn with the same budget; --register (with
--setting both) stores the replicates of both settings, and the wall time of the run, in the
package's data/tuning.json (a run of one controller replaces its entries there and keeps the
others, listing both runs and their wall times), from which the registered settings are read
(:mod:`nnpid_cosim.experiments.tuning.replicates`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from nnpid_cosim.errors import check_choice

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
    parser.add_argument("--setting", choices=("paper", "projected", "both"), default="projected",
                        help="paper (no Kd projection), projected (default) or both")  # fmt: skip
    parser.add_argument("--replicates", type=int, default=1, metavar="K",
                        help="independent studies per controller and setting, sampler seeds "
                        "S..S+K-1 (default 1)")  # fmt: skip
    parser.add_argument("--register", action="store_true",
                        help="store the records in nnpid_cosim/data/tuning.json (needs "
                        "--setting both); with --controller all the file holds this run "
                        "only, with one controller its entries are replaced and the others "
                        "kept")  # fmt: skip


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
    from nnpid_cosim.experiments.tuning import SEARCH_SPACES, check_seeds, tune
    from nnpid_cosim.experiments.tuning.lock import StudyLockedError, study_lock
    from nnpid_cosim.experiments.tuning.replicates import register_settings
    from nnpid_cosim.experiments.tuning.spaces import setting_space
    from nnpid_cosim.experiments.tuning.tuner import StudyMismatchError

    from ..cli import UsageError

    check_choice("controller", args.controller, [*SEARCH_SPACES, "all"], error=UsageError)
    controllers = list(SEARCH_SPACES) if args.controller == "all" else [args.controller]
    if args.budget < 1:
        raise UsageError(f"--budget must be >= 1, got {args.budget}")
    if args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    try:
        seeds = check_seeds(_seeds(args.seeds))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.replicates < 1:
        raise UsageError(f"--replicates must be >= 1, got {args.replicates}")
    if args.register and args.setting != "both":
        raise UsageError("--register writes the record of both settings: pass --setting both")
    settings = ["paper", "projected"] if args.setting == "both" else [args.setting]
    out = Path(args.out)
    studies = [(s, k, name) for s in settings for k in range(args.replicates)
               for name in controllers]  # fmt: skip
    folder = {key: out / key[0] / f"replicate-{key[1]}" for key in studies}
    for key in studies:
        db = folder[key] / key[2] / "study.sqlite3"
        if db.exists() and not args.resume:
            raise UsageError(f"{db} exists: pass --resume to continue it, or another --out")
        if args.resume and not db.exists():
            raise UsageError(f"nothing to resume: {db} does not exist")
    started = time.perf_counter()
    records: dict[str, dict[str, list]] = {s: {} for s in settings}
    for key in studies:
        setting, k, name = key
        try:
            with study_lock(folder[key], name) as lock:
                if lock.stale:
                    print(f"tune: took over the lock of the study {name} left by process "
                          f"{lock.stale.get('pid')}, which is no longer running",
                          file=sys.stderr)  # fmt: skip
                r = tune(
                    name, args.budget, folder[key], resume=args.resume, jobs=args.jobs,
                    seed=args.seed + k, seeds=seeds, space=setting_space(name, setting),
                    progress=lambda line: print(line, file=sys.stderr, flush=True),
                )  # fmt: skip
        except StudyLockedError as exc:
            raise UsageError(str(exc)) from None
        except StudyMismatchError as exc:
            raise UsageError(f"{exc} (resume with the same --seed and --seeds)") from None
        records[setting].setdefault(name, []).append(r)
        hits = ", ".join(f"{h['param']} {h['side']} {h['old']:g} -> {h['new']:g}"
                         for h in r["bounds_hit"]) or "none"  # fmt: skip
        print(f"{setting} replicate {k} {name}: best F = {r['best_value']:.4f} (trial "
              f"{r['best_trial']}) {r['best_params']}; bounds widened: {hits}")  # fmt: skip
    wall = time.perf_counter() - started
    print(f"tuning wall time {wall:.0f} s")
    if args.register:
        path = register_settings(records, wall_time_s=wall, merge=args.controller != "all")
        print(f"registered: {path}")
    print(
        f"trials and records in {out}/<setting>/replicate-<k>/<controller>/ (trials.csv, "
        "record.json, study.sqlite3)"
    )
    return 0
