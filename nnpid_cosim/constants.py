"""The project's defaults, written once: the communication step, the run length, the seeds,
the run modes, the weight limit of the learners.

Every module that needs one of these imports it from here; nothing else writes 1 ms.
"""

from __future__ import annotations

__all__ = ["STEP", "DURATION", "TUNING_SEEDS", "EVALUATION_SEEDS", "RUN_MODES", "WEIGHT_LIMIT"]

#: Communication step of the master and sample period of every controller (s): 1 ms.
STEP: float = 1e-3

#: Length of one experiment run (s).
DURATION: float = 5.0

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
