"""Ctrl-C during a campaign: :class:`InterruptGuard` (the first SIGINT stops starting runs,
a second abandons the ones in progress), :class:`OutputsInterruptGuard` (after the runs:
stop at once, remembering it) and :func:`ignore_sigint` for worker processes. Both guards
are a :class:`SigintHandler`, which installs and restores the handler."""

from __future__ import annotations

import signal
import sys
import threading
from typing import Any

__all__ = ["SigintHandler", "InterruptGuard", "OutputsInterruptGuard", "ignore_sigint"]


class SigintHandler:
    """A SIGINT handler as a context manager: ``_handle`` replaces Python's default handler
    while the block runs, in the main thread only and only over the default handler (a
    caller's own handler is left alone); ``requested`` says whether Ctrl-C came."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: Any = None

    def __enter__(self) -> Any:
        if (
            threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler
        ):
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def __exit__(self, *exc: Any) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None


class InterruptGuard(SigintHandler):
    """Ctrl-C (SIGINT) during a campaign: the first one stops starting new runs and lets the
    runs in progress finish (they are written); a second one raises KeyboardInterrupt.

    Installed only in the main thread and only where SIGINT has Python's default handler.
    Used as a context manager; ``requested`` says whether Ctrl-C came.

    Parameters
    ----------
    stream : file-like, optional
        Where the notice goes (default stderr).
    """

    def __init__(self, stream: Any = None) -> None:
        super().__init__()
        self.stream = stream

    def _handle(self, signum: int, frame: Any) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print(
            "\ninterrupted: finishing the run(s) in progress, then stopping "
            "(Ctrl-C again to abandon them)",
            file=self.stream or sys.stderr,
            flush=True,
        )


class OutputsInterruptGuard(SigintHandler):
    """SIGINT after the runs (the outputs of ``reproduce``): KeyboardInterrupt at once, as
    Python's default handler, and remembered (``requested``), so that one swallowed on the
    way (IPOPT turns it into a failed solve) still stops the command."""

    def _handle(self, signum: int, frame: Any) -> None:
        self.requested = True
        raise KeyboardInterrupt


def ignore_sigint() -> None:
    """Worker initializer: Ctrl-C is for the parent, which lets running runs finish; the
    project's warnings print as one-line notes, as in the parent's command line."""
    from nnpid_cosim.errors import show_warnings_as_notes

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    show_warnings_as_notes()
