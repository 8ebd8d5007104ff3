"""The tuning objective: one number per setting, the same for every controller.

Cost of one run of task T (seed s), per joint j, with e = r - q in degrees:

.. math::

    J_T(s) = \\sum_j \\Big[\\underbrace{\\int_0^{t_{end}} |e_j|\\,dt}_{IAE_j\\ (deg\\,s)}
        + 10 \\max_{t \\ge t_{end} - 0.5} |e_j|\\ (deg)
        + 5\\,\\mathrm{rms}_{t \\ge t_{end} - 0.5}(u_j(t_k) - u_j(t_{k-1}))\\ (V)\\Big]

(IAE by the rectangle rule on the 1 ms grid; the tail is the last 0.5 s, or the last half of
a shorter run). A diverged or failed run, or one with a non-finite sample, costs
:data:`INFEASIBLE` instead of its normalised cost. The objective of a setting is

.. math::

    F = \\Big(\\prod_{T \\in \\mathcal T}
        \\min\\Big(\\frac{\\max_{s} J_T(s)}{J_T^{\\mathrm{ref}}},\\ \\mathrm{INFEASIBLE}\\Big)
        \\Big)^{1/|\\mathcal T|},

the worst seed of each task, divided by the worst cost :math:`J_T^{ref}` of the fixed SIMC
PID (``pid-tuned``) on the same task and seeds, and the geometric mean of these ratios over
the tasks: F = 1 is "as good as SIMC", halving the cost of any one task lowers F by the same
factor, and no task dominates because of its size (a 90 deg step has a hundred times the IAE
of a 5 deg step) or because SIMC happens to be very good on it. Smaller is better.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor
from typing import TYPE_CHECKING, Any

import numpy as np

from nnpid_cosim.constants import STEP
from nnpid_cosim.experiments.tuning.spaces import SearchSpace

if TYPE_CHECKING:  # the scenarios (and python-control) load only when a run is made
    from nnpid_cosim.experiments.scenarios import Scenario

__all__ = [
    "INFEASIBLE",
    "TAIL_WEIGHT",
    "CHATTER_WEIGHT",
    "REFERENCE_CONTROLLER",
    "run_cost",
    "task_costs",
    "reference_costs",
    "objective_value",
]

#: Normalised cost of a task whose run diverged, failed or left finite numbers (1).
INFEASIBLE: float = 100.0
#: Weight of the tail error (1/s: 0.1 deg of residual error costs 1 deg s of IAE).
TAIL_WEIGHT: float = 10.0
#: Weight of the tail command chatter (deg s / V: 0.2 V rms of du costs 1 deg s).
CHATTER_WEIGHT: float = 5.0
#: The controller whose cost normalises each task.
REFERENCE_CONTROLLER: str = "pid-tuned"


def run_cost(time: np.ndarray, r: np.ndarray, q: np.ndarray, u: np.ndarray) -> float:
    """:math:`J_T(s)` of one run (module docstring) from its traces.

    Parameters
    ----------
    time : ndarray (N,)
        Sample times (s).
    r, q : ndarray (N, 4)
        Reference and joint angles (rad).
    u : ndarray (N, 4)
        Commands (V).

    Returns
    -------
    float
        The cost (deg s), ``inf`` if any sample is non-finite.
    """
    e = np.degrees(np.asarray(r) - np.asarray(q))
    u = np.asarray(u)
    if e.size == 0 or not (np.all(np.isfinite(e)) and np.all(np.isfinite(u))):
        return math.inf
    t_end = float(time[-1])
    tail = np.asarray(time) >= t_end - min(0.5, t_end / 2)
    iae = np.abs(e[1:]).sum(axis=0) * STEP
    tail_error = np.abs(e[tail]).max(axis=0)
    du = np.diff(u[tail], axis=0)
    chatter = np.sqrt(np.mean(du**2, axis=0)) if len(du) else np.zeros(u.shape[1])
    return float(np.sum(iae + TAIL_WEIGHT * tail_error + CHATTER_WEIGHT * chatter))


def _task_runs(job: tuple[str, dict, Scenario, tuple[int, ...], float | None]) -> list[float]:
    """Costs of the seeds of one (controller, settings, task): the seeds are variants of one
    diagram run in one batch (:func:`~nnpid_cosim.experiments.scenario_batch.run_scenario_batch`,
    each run as ``run_scenario`` gives it); module-level for process pools."""
    base, kwargs, task, seeds, t_end = job
    from ...controllers import make_controller
    from ..scenario_batch import run_scenario_batch

    # the class defaults with the trial's settings (never the record the tuner replaces)
    controller = make_controller(base, seed=seeds[0], registered=False, **kwargs)
    runs = run_scenario_batch(task, controller, seeds, t_end=t_end)
    return [
        math.inf if run.diverged or run.failed else run_cost(run.time, run.r, run.q, run.u)
        for run in runs
    ]


def task_costs(
    base: str,
    kwargs: Mapping[str, Any],
    tasks: Sequence[Scenario],
    seeds: Sequence[int],
    *,
    t_end: float | None = None,
    executor: Executor | None = None,
) -> dict[str, list[float]]:
    """The costs :math:`J_T(s)` of one setting: ``{task name: [cost per seed]}``.

    ``base`` is the registry name whose class is built with ``kwargs`` (plus ``seed``), from
    the class defaults (``make_controller(base, registered=False, **kwargs)``);
    ``t_end`` (s) overrides every task's duration; ``executor`` runs the tasks in parallel
    (the result does not depend on it). The seeds of a task run as one batch.
    """
    if not seeds:
        return {}
    jobs = [(base, dict(kwargs), task, tuple(int(s) for s in seeds), t_end) for task in tasks]
    costs = list(executor.map(_task_runs, jobs)) if executor else [_task_runs(j) for j in jobs]
    return {task.name: list(c) for task, c in zip(tasks, costs, strict=True)}


def reference_costs(
    tasks: Sequence[Scenario],
    seeds: Sequence[int],
    *,
    t_end: float | None = None,
    executor: Executor | None = None,
) -> dict[str, float]:
    """:math:`J_T^{ref}` per task: the worst cost of ``pid-tuned`` over ``seeds`` (one seed
    when no task has measurement noise: the controller is deterministic)."""
    from nnpid_cosim.controllers import controller_settings

    seeds = seeds if any(t.noise_sigma_deg > 0 for t in tasks) else seeds[:1]
    costs = task_costs("pid-tuned", controller_settings(REFERENCE_CONTROLLER), tasks, seeds,
                       t_end=t_end, executor=executor)  # fmt: skip
    for name, per_seed in costs.items():
        if not all(math.isfinite(c) and c > 0 for c in per_seed):
            raise RuntimeError(
                f"the reference {REFERENCE_CONTROLLER} has costs {per_seed} on {name}"
            )
    return {name: max(c) for name, c in costs.items()}


def objective_value(
    costs: Mapping[str, Sequence[float]], reference: Mapping[str, float]
) -> tuple[float, dict[str, float]]:
    """F (module docstring) and the normalised cost of each task."""
    normalised = {}
    for name, per_seed in costs.items():
        worst = max(per_seed)
        value = worst / reference[name] if math.isfinite(worst) else INFEASIBLE
        normalised[name] = min(value, INFEASIBLE)
    return float(np.exp(np.mean(np.log(list(normalised.values()))))), normalised


def space_kwargs(space: SearchSpace, params: Mapping[str, Any]) -> dict[str, Any]:
    """The class keyword arguments of a trial: the fixed settings and the sampled ones."""
    return {**space.fixed, **params}
