"""The error of every FMU problem: a hostile file, a refused variable, a failed FMI call."""

from __future__ import annotations

from ..base import BlockError

__all__ = ["FMUError", "STATUS_LABELS"]

#: Labels of the FMI status codes 0..5 (fmi2Status / fmi3Status; 5 is FMI 2's fmi2Pending).
STATUS_LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")


class FMUError(BlockError):
    """An FMU was refused, or an FMI call failed.

    Attributes
    ----------
    function : str
        The FMI function (``"fmi2DoStep"``, ``"fmi3UpdateDiscreteStates"``, ...), empty for
        errors outside a call.
    status : int or None
        Its status (2 discard, 3 error, 4 fatal), None for errors outside a call.
    time : float or None
        Simulation time (s) of the call.
    log : list of str
        The FMU's log messages around the failure (oldest first).
    """

    def __init__(
        self,
        message: str,
        *,
        function: str = "",
        status: int | None = None,
        time: float | None = None,
        log: list[str] | None = None,
    ) -> None:
        super().__init__(message)
        self.function = function
        self.status = status
        self.time = time
        self.log = list(log or [])
