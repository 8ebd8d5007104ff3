"""What the workers' fork server loads before it forks them
(:data:`nnpid_cosim.experiments.fork_server.PRELOAD`): the sweep pipeline, the scenarios and
the code version, so that every worker forked from it has them at no cost.

:func:`~nnpid_cosim.experiments.sweep.worker.code_version` hashes the package's sources
(about 0.1-0.2 s); computed here, once, instead of in each worker at its first run. The
value is the same: the sources are those of this session.
"""

from __future__ import annotations

import nnpid_cosim.experiments.scenarios  # noqa: F401 - loaded for the workers
from nnpid_cosim.experiments.sweep.worker import code_version

__all__ = ["VERSION"]

#: the code version of this session, computed once in the fork server
VERSION = code_version()
