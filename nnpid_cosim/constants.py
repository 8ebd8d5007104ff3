"""The project's defaults, written once: the communication step, the run length, the seeds,
the run modes, the weight limit of the learners.

Every module that needs one of these imports it from here; nothing else writes 1 ms.
"""

from __future__ import annotations

__all__ = [
    "STEP", "DURATION", "DEFAULT_SEED", "TUNING_SEEDS", "EVALUATION_SEEDS", "RUN_MODES",
    "WEIGHT_LIMIT",
]  # fmt: skip

#: Communication step of the master and sample period of every controller (s): 1 ms.
STEP: float = 1e-3

#: Length of one experiment run (s).
DURATION: float = 5.0

#: The one default seed of every random block (the learning controllers' initial weights, the
#: measurement noise), of ``simulate``, ``run_scenario`` and of a controller FMU built without
#: ``--seed``: a run that names no seed is the same run every time. Deliberately neither a
#: tuning seed (0-4) nor an evaluation seed (100-119), so that a default run is never taken
#: for one the results were tuned or computed on; 1000 is also the seed the controller FMUs
#: were always built with, so they are unchanged. ``seed="random"`` draws a seed explicitly
#: (:func:`nnpid_cosim.seeds.resolve_seed`) and records it.
DEFAULT_SEED: int = 1000

#: Seeds on which settings may be chosen (tuning); never used for reported results.
TUNING_SEEDS: tuple[int, ...] = tuple(range(0, 5))

#: Seeds on which results are reported (20 seeds, 100-119); never used for tuning.
EVALUATION_SEEDS: tuple[int, ...] = tuple(range(100, 120))

#: Run modes of a diagram (``Diagram.run(mode=...)``): ``"auto"`` (the default) is
#: ``"accelerated"`` when every block has a symbolic form and ``"normal"`` otherwise (with one
#: note naming the blocks); ``"normal"``: the Python master calls every block at every
#: sample; ``"accelerated"``: the whole diagram runs as one compiled C loop (the same results).
RUN_MODES: tuple[str, ...] = ("auto", "normal", "accelerated")

#: Largest magnitude a learning controller's weight may reach before the run counts as
#: diverged (dimensionless; the tuned controllers stay below 20 on every scenario). The
#: scenarios' weight check and the controller FMUs' ``weight_limit`` default both use it.
WEIGHT_LIMIT: float = 1e6
