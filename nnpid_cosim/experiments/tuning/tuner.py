"""The tuner: a seeded Optuna TPE search in a SQLite study that resumes.

One study per controller in ``OUT/<controller>/study.sqlite3``. Each trial samples the
controller's :mod:`~nnpid_cosim.experiments.tuning.spaces` entry with the bounds in force,
evaluates the
:mod:`~nnpid_cosim.experiments.tuning.objective` on the tuning tasks and seeds, and is appended to
``OUT/<controller>/trials.csv``. After each trial from the last startup trial on, a best
setting on a bound widens that bound for the next trials (the record lists every widening).
``OUT/<controller>/record.json`` is the
record: budget, every trial, the best value and setting, the bounds and the widenings.

Determinism: trial n is sampled by a ``TPESampler`` seeded with ``seed`` and n, from the
completed trials in the study; a run interrupted and resumed therefore samples exactly what an
uninterrupted one does, and completed trials are never run again (a trial interrupted while
running is marked failed and sampled anew). Parallel jobs evaluate the runs of one trial side
by side and change nothing else.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from nnpid_cosim.analysis.atomic import atomic_write_text
from nnpid_cosim.constants import EVALUATION_SEEDS, TUNING_SEEDS
from nnpid_cosim.errors import NnpidCosimError
from nnpid_cosim.experiments.tuning import objective as obj
from nnpid_cosim.experiments.tuning.spaces import (
    EDGE_FRACTION,
    WIDEN_FACTOR,
    Choice,
    Parameter,
    SearchSpace,
    get_space,
    hard_limits,
)

if TYPE_CHECKING:
    from nnpid_cosim.experiments.scenarios import Scenario

__all__ = ["N_STARTUP_TRIALS", "StudyMismatchError", "check_seeds", "tune", "widen_bounds"]

#: Random (startup) trials before TPE models the history, the same for every controller.
N_STARTUP_TRIALS: int = 10


class StudyMismatchError(NnpidCosimError, ValueError):
    """A study to resume was made with other settings (sampler seed, seeds, tasks)."""


Evaluator = Callable[[dict[str, Any]], tuple[float, dict[str, float]]]


def check_seeds(seeds: Sequence[int]) -> tuple[int, ...]:
    """The tuning seeds as ints; a ``ValueError`` for none, a non-integer or an evaluation seed."""
    seeds = tuple(seeds)
    if not seeds:
        raise ValueError("give at least one tuning seed (default 0-4)")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)):
            raise ValueError(f"tuning seeds must be integers, got {s!r}")
    bad = sorted(int(s) for s in seeds if int(s) in EVALUATION_SEEDS)
    if bad:
        raise ValueError(
            f"seed(s) {', '.join(map(str, bad))} are evaluation seeds "
            f"({EVALUATION_SEEDS[0]}-{EVALUATION_SEEDS[-1]}): settings are never tuned on them; "
            f"use the tuning seeds {TUNING_SEEDS[0]}-{TUNING_SEEDS[-1]}"
        )
    return tuple(int(s) for s in seeds)


def _distributions(space: SearchSpace, bounds: Mapping[str, Sequence[float]]) -> dict:
    from optuna.distributions import CategoricalDistribution, FloatDistribution

    out = {}
    for p in space.parameters:
        if isinstance(p, Choice):
            out[p.name] = CategoricalDistribution(p.choices)
        else:
            low, high = bounds[p.name]
            out[p.name] = FloatDistribution(low, high, log=p.log)
    return out


def widen_bounds(
    space: SearchSpace, bounds: Mapping[str, Sequence[float]], best: Mapping[str, Any]
) -> list[dict[str, Any]]:
    """The widenings due for the best setting ``best``: a list of ``{param, side, old, new}``.

    A real setting whose value lies in the outer :data:`EDGE_FRACTION` of its range (log
    units on a log scale) moves that bound out by :data:`WIDEN_FACTOR` (log) or half the
    range (linear), never past the hard limit; a bound at its hard limit stays.
    """
    changes = []
    for p in space.parameters:
        if not isinstance(p, Parameter):
            continue
        low, high = bounds[p.name]
        hard_low, hard_high = hard_limits(space, p)
        value = float(best[p.name])
        f = (lambda x: math.log(x)) if p.log else (lambda x: x)
        frac = (f(value) - f(low)) / (f(high) - f(low))
        if frac >= 1 - EDGE_FRACTION and high < hard_high:
            new = high * WIDEN_FACTOR if p.log else high + (high - low) / 2
            changes.append({"param": p.name, "side": "high", "old": high,
                            "new": min(new, hard_high)})  # fmt: skip
        if frac <= EDGE_FRACTION and low > hard_low:
            new = low / WIDEN_FACTOR if p.log else low - (high - low) / 2
            changes.append({"param": p.name, "side": "low", "old": low,
                            "new": max(new, hard_low)})  # fmt: skip
    return changes


def _simulation_evaluator(
    space: SearchSpace,
    tasks: Sequence[Scenario],
    seeds: Sequence[int],
    reference: Mapping[str, float],
    t_end: float | None,
    executor,
) -> Evaluator:
    noisy = any(t.noise_sigma_deg > 0 for t in tasks)  # the noise is drawn from the seed
    run_seeds = seeds if space.seeded or noisy else seeds[:1]

    def evaluate(params: dict[str, Any]) -> tuple[float, dict[str, float]]:
        costs = obj.task_costs(space.base, obj.space_kwargs(space, params), tasks, run_seeds,
                               t_end=t_end, executor=executor)  # fmt: skip
        return obj.objective_value(costs, reference)

    return evaluate


def _study(path: Path, name: str, sampler=None):
    import optuna

    return optuna.load_study(study_name=name, storage=f"sqlite:///{path}", sampler=sampler)


def _write_trial(path: Path, row: dict[str, Any]) -> None:
    new = not path.exists()
    with path.open("a", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(row))
        if new:
            writer.writeheader()
        writer.writerow(row)


def tune(
    controller: str,
    budget: int,
    out: str | Path,
    *,
    resume: bool = False,
    jobs: int = 1,
    seed: int = 0,
    seeds: Sequence[int] = TUNING_SEEDS,
    tasks: Sequence[Scenario] | None = None,
    t_end: float | None = None,
    evaluate: Evaluator | None = None,
    space: SearchSpace | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Tune one controller until its study holds ``budget`` completed trials.

    Parameters
    ----------
    controller : str
        A name of :data:`~nnpid_cosim.experiments.tuning.spaces.SEARCH_SPACES`.
    budget : int
        Completed trials (objective evaluations) the study ends with, >= 1.
    out : path-like
        Output folder; the study is ``out/<controller>/study.sqlite3``.
    resume : bool
        Continue an existing study (an existing study without it is an error, and so is
        ``resume`` without one).
    jobs : int
        Worker processes for the runs of a trial (1: in this process).
    seed : int
        Seed of the sampler.
    seeds : sequence of int
        Tuning seeds (default 0-4); an evaluation seed (100-119) is refused.
    tasks : sequence of Scenario, optional
        The tuning tasks (default :data:`~nnpid_cosim.experiments.tasks.TUNING_TASKS`).
    t_end : float, optional
        Override of every task's duration (s), for quick checks.
    evaluate : callable, optional
        Replaces the simulation: ``params -> (F, {task: normalised cost})`` (tests).
    space : SearchSpace, optional
        Replaces the registered search space (tests).
    progress : callable, optional
        Called with one line per trial.

    Returns
    -------
    dict
        The record (also written to ``out/<controller>/record.json``).
    """
    import optuna

    space = get_space(controller) if space is None else space
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ValueError(f"budget must be an integer >= 1 (trials), got {budget!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    seeds = check_seeds(seeds)
    if tasks is None:
        from nnpid_cosim.experiments.tasks import TUNING_TASKS

        tasks = list(TUNING_TASKS.values())
    folder = Path(out) / controller
    db = folder / "study.sqlite3"
    config = {"controller": controller, "sampler_seed": int(seed), "seeds": list(seeds),
              "tasks": [t.name for t in tasks], "t_end": t_end,
              "n_startup_trials": N_STARTUP_TRIALS}  # fmt: skip
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    if db.exists() and not resume:
        raise FileExistsError(f"{db} exists: pass --resume to continue it, or another --out")
    if resume and not db.exists():
        raise FileNotFoundError(f"nothing to resume: {db} does not exist")
    folder.mkdir(parents=True, exist_ok=True)
    executor = ProcessPoolExecutor(jobs) if jobs > 1 and evaluate is None else None
    try:
        if not resume:
            study = optuna.create_study(study_name=controller, storage=f"sqlite:///{db}",
                                        direction="minimize")  # fmt: skip
            study.set_user_attr("config", config)
            study.set_user_attr("bounds", space.bounds())
            study.set_user_attr("widenings", [])
        study = _study(db, controller)
        if study.user_attrs.get("config") != config:
            made = study.user_attrs.get("config")
            raise StudyMismatchError(
                f"{db} was made with other settings: {made}; asked for {config}"
            )
        if "reference_costs" not in study.user_attrs:  # also after an interrupted start
            reference = {} if evaluate else obj.reference_costs(tasks, seeds, t_end=t_end,
                                                                executor=executor)  # fmt: skip
            study.set_user_attr("reference_costs", reference)
        for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
            study.tell(t.number, state=optuna.trial.TrialState.FAIL)  # interrupted: sample anew
        if evaluate is None:
            reference = study.user_attrs["reference_costs"]
            evaluate = _simulation_evaluator(space, tasks, seeds, reference, t_end, executor)
        _run_trials(study, db, controller, space, budget, seed, evaluate, folder, progress)
    finally:
        if executor is not None:
            executor.shutdown()
    record = _record(_study(db, controller), space, budget)
    atomic_write_text(folder / "record.json", json.dumps(record, indent=1) + "\n")
    return record


def _complete(study) -> list:
    import optuna

    return study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))


def _run_trials(study, db, controller, space, budget, seed, evaluate, folder, progress) -> None:
    import optuna

    while (n := len(_complete(study))) < budget:
        sampler_seed = int(np.random.SeedSequence([int(seed), n]).generate_state(1)[0])
        sampler = optuna.samplers.TPESampler(seed=sampler_seed, n_startup_trials=N_STARTUP_TRIALS)
        study = _study(db, controller, sampler)
        bounds = study.user_attrs["bounds"]
        trial = study.ask(_distributions(space, bounds))
        start = time.perf_counter()
        value, per_task = evaluate(dict(trial.params))
        wall = time.perf_counter() - start
        trial.set_user_attr("per_task", per_task)
        trial.set_user_attr("bounds", bounds)
        trial.set_user_attr("wall_time_s", round(wall, 3))
        study.tell(trial, value)
        _write_trial(folder / "trials.csv", {
            "trial": n, "optuna_trial": trial.number, "value": value, **trial.params,
            **{f"cost[{k}]": v for k, v in per_task.items()}, "wall_time_s": round(wall, 3),
        })  # fmt: skip
        best = study.best_trial
        # widen once the model-based phase starts: a random startup sample is no optimum
        changes = widen_bounds(space, bounds, best.params) if n + 1 >= N_STARTUP_TRIALS else []
        if changes:
            new_bounds = {k: list(v) for k, v in bounds.items()}
            for c in changes:
                new_bounds[c["param"]][0 if c["side"] == "low" else 1] = c["new"]
                c.update(after_trial=n, best_trial=best.number, best_value=best.value)
            study.set_user_attr("bounds", new_bounds)
            study.set_user_attr("widenings", study.user_attrs["widenings"] + changes)
        if progress:
            widened = "; ".join(f"widened {c['param']} {c['side']} {c['old']:g} -> {c['new']:g}"
                                for c in changes)  # fmt: skip
            progress(f"{controller} trial {n + 1}/{budget}: F = {value:.4f} "
                     f"(best {best.value:.4f}) {wall:.1f} s {widened}".rstrip())  # fmt: skip


def _record(study, space: SearchSpace, budget: int) -> dict[str, Any]:
    trials = _complete(study)
    best = study.best_trial
    return {
        "controller": space.controller,
        "class": space.base,
        "budget": budget,
        "n_trials": len(trials),
        "config": study.user_attrs["config"],
        "objective": "geometric mean over tasks of max over seeds J_T / J_T(pid-tuned) "
        "(infeasible task: 100); smaller is better",
        "reference_costs": study.user_attrs["reference_costs"],
        "search_space": [_describe(p) for p in space.parameters],
        "fixed": dict(space.fixed),
        "bounds_initial": space.bounds(),
        "bounds_final": study.user_attrs["bounds"],
        "bounds_hit": study.user_attrs["widenings"],
        "best_value": best.value,
        "best_trial": best.number,
        "best_params": best.params,
        "settings": {**space.fixed, **best.params},
        "trials": [
            {
                "number": t.number,
                "value": t.value,
                "params": t.params,
                "per_task": t.user_attrs.get("per_task"),
                "bounds": t.user_attrs.get("bounds"),
                "wall_time_s": t.user_attrs.get("wall_time_s"),
            }
            for t in trials
        ],  # fmt: skip
        "wall_time_s": round(sum(t.user_attrs.get("wall_time_s", 0.0) for t in trials), 1),
    }


def _describe(p: Parameter | Choice) -> dict[str, Any]:
    if isinstance(p, Choice):
        return {"name": p.name, "choices": list(p.choices), "unit": p.unit, "meaning": p.meaning}
    return {"name": p.name, "low": p.low, "high": p.high, "log": p.log, "unit": p.unit,
            "meaning": p.meaning}  # fmt: skip
