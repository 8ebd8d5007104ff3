"""The project's defaults, written once: the joint count, the drive's command limit, the
communication step, the run length, the seeds, the run modes, the weight limit of the
learners and the registered settings' file.

Every module that needs one of these imports it from here; nothing else writes 1 ms, 5 V or
the joint count 4.
"""

from __future__ import annotations

from pathlib import Path

__all__ = [
    "N_JOINTS", "U_MAX", "STEP", "DURATION", "DEFAULT_SEED", "TUNING_SEEDS", "EVALUATION_SEEDS",
    "RUN_MODES", "WEIGHT_LIMIT", "TUNING_JSON",
]  # fmt: skip

#: Joints of the benchmark arm (and so the width of ``r``, ``q``, ``u`` and ``tau_d``).
N_JOINTS: int = 4

#: The drive's command limit u_max (V): every controller's output and the drive's input are
#: saturated to +-5 V (the plant's ``command_limit`` default, the paper's value).
U_MAX: float = 5.0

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

#: The registered settings of the controllers, written by ``nnpid-cosim tune --register``.
TUNING_JSON: Path = Path(__file__).resolve().parent / "data" / "tuning.json"
