"""Equal tuning of every controller with settings: one objective, one budget, one tuning set.

- :mod:`.spaces`: the search space of each controller (one table, with units);
- :mod:`.objective`: the objective (normalised worst-seed cost over the tuning tasks);
- :mod:`.tuner`: the seeded Optuna TPE search in a resumable SQLite study, with bound
  widening;
- :mod:`.registry`: the registered record ``nnpid_cosim/data/tuning.json``.

Run it with ``nnpid-cosim tune --controller NAME --budget N``.
"""

from __future__ import annotations

from nnpid_cosim.experiments.tuning.objective import (
    INFEASIBLE,
    objective_value,
    reference_costs,
    run_cost,
    task_costs,
)
from nnpid_cosim.experiments.tuning.registry import TUNING_JSON, register, registered
from nnpid_cosim.experiments.tuning.spaces import (
    SEARCH_SPACES,
    Choice,
    Parameter,
    SearchSpace,
    get_space,
)
from nnpid_cosim.experiments.tuning.tuner import N_STARTUP_TRIALS, check_seeds, tune, widen_bounds

__all__ = [
    "INFEASIBLE",
    "N_STARTUP_TRIALS",
    "SEARCH_SPACES",
    "TUNING_JSON",
    "Choice",
    "Parameter",
    "SearchSpace",
    "check_seeds",
    "get_space",
    "objective_value",
    "reference_costs",
    "register",
    "registered",
    "run_cost",
    "task_costs",
    "tune",
    "widen_bounds",
]
