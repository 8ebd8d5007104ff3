"""The fork server that the local workers of a campaign start from (POSIX).

The workers of :class:`~nnpid_cosim.experiments.sweep.engines.WorkerPool` are forked from
one fork server that has imported the simulation code (:data:`PRELOAD`), so a worker starts
in milliseconds instead of importing numpy, casadi and the package again. The fork server
is a single-threaded process of its own, so forking it is safe.

Starting the fork server takes as long as its imports (about half a second). The parent
does not need to wait for it: :func:`start` launches it in the background and returns, so
that ``nnpid-cosim sweep`` starts it before it imports the sweep and the two import side by side;
the first worker is then forked as soon as the fork server is ready. This module imports
only :mod:`multiprocessing`, so that it can be imported before the rest of the package.
"""

from __future__ import annotations

import contextlib
import multiprocessing
from typing import Any

__all__ = ["FIGURES", "PRELOAD", "context", "start"]

#: What the fork server imports before it forks the first worker (the sweep pipeline, the
#: scenarios, and the code version that every result records, computed once).
PRELOAD: tuple[str, ...] = ("nnpid_cosim.experiments.sweep.preload",)

#: Also imported when the workers will draw figures (matplotlib with the Agg backend: about
#: half a second, paid once in the fork server instead of in every worker).
FIGURES: tuple[str, ...] = ("nnpid_cosim.analysis.figures",)


def context(figures: bool = False) -> Any:
    """The multiprocessing context of the workers: a fork server that imports
    :data:`PRELOAD` (and :data:`FIGURES` with ``figures``) (POSIX), else spawn.

    The preload applies when the fork server starts: a fork server already running (started
    by another part of this process) is used as it is.
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():  # pragma: no cover
        return multiprocessing.get_context("spawn")
    forkserver = multiprocessing.get_context("forkserver")
    with contextlib.suppress(Exception):
        forkserver.set_forkserver_preload(list(PRELOAD + (FIGURES if figures else ())))
    return forkserver


def start(figures: bool = False) -> None:
    """Start the fork server now, in the background, unless it runs already (a no-op where
    there is no fork server); ``figures``: the workers will draw figures (:data:`FIGURES`).
    Workers started later are forked from it at once."""
    ctx = context(figures)
    if ctx.get_start_method() != "forkserver":  # pragma: no cover - not POSIX
        return
    from multiprocessing import forkserver

    forkserver.ensure_running()
