"""Cost of one tuning trial (the runs of one objective evaluation) in each run mode, and the
estimate of a full tuning run from it.

A trial of ``nnpid-cosim tune`` runs every tuning task
(:data:`~nnpid_cosim.experiments.tasks.TUNING_TASKS`, 3 s each) on every tuning seed (0-4)
with one setting of the controller. The script runs those runs for ``--controller`` (its
registered settings) in the normal mode (the Python master), the accelerated mode (one
compiled C loop per run; the compile is done once, before the timing), and as the tuner
runs them: :func:`~nnpid_cosim.experiments.tuning.objective.task_costs`, the seeds of each
task one ``run_scenario_batch`` (one call of the compiled loop), in this process. It prints
the wall and CPU time (``time.process_time``) per trial, and the CPU time of a full run of
``--controllers`` tuned controllers x 2 settings x ``--replicates`` x ``--budget`` trials.

Usage::

    python benchmarks/bench_tuning_trial.py [--controller nnpid-ac] [--budget 60]
        [--replicates 3] [--controllers 5]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from nnpid_cosim.constants import TUNING_SEEDS
from nnpid_cosim.experiments.scenarios import run_scenario
from nnpid_cosim.experiments.tasks import TUNING_TASKS

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import machine_description  # noqa: E402


def trial(controller: str, mode: str) -> tuple[float, float]:
    """Wall and CPU time (s) of the runs of one trial."""
    wall, cpu = time.perf_counter(), time.process_time()
    for task in TUNING_TASKS.values():
        for seed in TUNING_SEEDS:
            run_scenario(task, controller, seed=seed, mode=mode)
    return time.perf_counter() - wall, time.process_time() - cpu


def tuner_trial(controller: str) -> tuple[float, float]:
    """Wall and CPU time (s) of one trial as the tuner runs it (task_costs, batches)."""
    from nnpid_cosim.controllers import CONTROLLERS, controller_settings
    from nnpid_cosim.experiments.tuning.objective import task_costs

    base = controller if controller in CONTROLLERS else "nnpid-ac"
    wall, cpu = time.perf_counter(), time.process_time()
    costs = task_costs(base, controller_settings(controller), list(TUNING_TASKS.values()),
                       list(TUNING_SEEDS))  # fmt: skip
    assert sum(len(c) for c in costs.values()) == len(TUNING_TASKS) * len(TUNING_SEEDS)
    return time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="nnpid-ac")
    parser.add_argument("--budget", type=int, default=60)
    parser.add_argument("--replicates", type=int, default=3)
    parser.add_argument("--controllers", type=int, default=5, help="tuned controllers")
    args = parser.parse_args()
    print(f"machine: {machine_description()}; load {os.getloadavg()}")
    runs = len(TUNING_TASKS) * len(TUNING_SEEDS)
    trials = args.controllers * 2 * args.replicates * args.budget
    for mode in ("normal", "accelerated", "tuner"):
        for task in TUNING_TASKS.values():  # compile (accelerated) and warm the caches
            run_scenario(task, args.controller, seed=0, t_end=0.01,
                         mode="normal" if mode == "normal" else "accelerated")  # fmt: skip
        if mode == "tuner":
            wall, cpu = tuner_trial(args.controller)
        else:
            wall, cpu = trial(args.controller, mode)
        print(f"{mode}: one trial ({runs} runs of 3 s) {wall:.1f} s wall, {cpu:.1f} s CPU; "
              f"{trials} trials: {trials * cpu / 3600:.2f} CPU-hours, "
              f"{trials * cpu / 2 / 60:.0f} min on two free cores")  # fmt: skip


if __name__ == "__main__":
    main()
