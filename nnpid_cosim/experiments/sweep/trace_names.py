"""Where a campaign keeps each run's trace: ``<root>/traces/<name>.csv``.

Two namings (:data:`TRACE_NAMES`): ``named``, ``<scenario>_<controller>_seed<seed>`` (the
main campaign of ``reproduce``, one run per scenario, controller and seed), and ``run_id``
(campaigns whose runs differ in more than those three: the variants, the tuned settings).
Both the campaign's master (:mod:`~nnpid_cosim.experiments.sweep.campaign`) and the workers
that write the traces themselves (:mod:`~nnpid_cosim.experiments.sweep.batches`) use it.
"""

from __future__ import annotations

import os
from pathlib import Path

from nnpid_cosim.errors import check_choice
from nnpid_cosim.experiments.sweep.expand import RunConfig

__all__ = ["TRACE_NAMES", "trace_path"]

#: the accepted trace namings
TRACE_NAMES = ("named", "run_id")


def trace_path(root: str | os.PathLike, config: RunConfig, naming: str = "named") -> Path:
    """Where the trace of ``config`` goes in the campaign folder ``root``."""
    check_choice("trace naming", naming, TRACE_NAMES)
    if naming == "run_id":
        name = config.run_id
    else:  # "named"
        name = f"{config.scenario}_{config.controller}_seed{config.seed}"
    return Path(root) / "traces" / f"{name}.csv"
