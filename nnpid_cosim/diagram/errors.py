"""The errors of a diagram: refused before a run, or raised by a block during one.

Every run-time error carries the partial result in ``.result`` and describes itself as a
plain dict (:meth:`SimulationError.to_dict`) for error records.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from nnpid_cosim.errors import NnpidCosimError
from nnpid_cosim.run_status import RunStatus

from ..blocks.base import Block, BlockError

if TYPE_CHECKING:
    from .result import SimulationResult

__all__ = [
    "AccelerationError",
    "DiagramError",
    "DivergenceError",
    "NonFiniteOutputWarning",
    "NonFiniteSignalError",
    "NotAcceleratedWarning",
    "SimulationError",
    "WatchCheck",
    "run_status_of",
]


class DiagramError(NnpidCosimError, ValueError):
    """The diagram is inconsistent; ``problems`` lists one message per problem."""

    def __init__(self, problems: Sequence[str]) -> None:
        self.problems = list(problems)
        if len(self.problems) == 1:
            message = self.problems[0]
        else:
            lines = "\n".join(f"  - {p}" for p in self.problems)
            message = f"the diagram has {len(self.problems)} problems:\n{lines}"
        super().__init__(message)


class NonFiniteOutputWarning(NnpidCosimError, RuntimeWarning):
    """A recorded signal holds a NaN or an Inf that no block reads, so the run went on.

    ``signals`` maps each such signal to the first time (s) it is not finite. A NaN that
    reaches an input a block reads stops the run instead (:class:`NonFiniteSignalError`).
    ``nnpid-cosim simulate --strict`` turns the warning into exit status 1.
    """

    def __init__(self, signals: dict[str, float]) -> None:
        self.signals = dict(signals)
        # the arguments are the constructor's, so that the warning can be rebuilt from them
        # (pickle, and pytest-xdist's workers, call ``cls(*args)``); the text is __str__
        super().__init__(self.signals)

    def __str__(self) -> str:
        listed = ", ".join(f"{s!r} from t = {t:.6g} s" for s, t in self.signals.items())
        return (
            f"non-finite values (NaN or Inf) in the recorded signal"
            f"{'s' if len(self.signals) > 1 else ''} {listed}; no block reads "
            f"{'them' if len(self.signals) > 1 else 'it'}, so the run went on "
            "(result.non_finite() lists them; simulate --strict exits 1)"
        )


class AccelerationError(DiagramError):
    """The diagram cannot run with ``mode="accelerated"``: a block has no symbolic (CasADi)
    form, or a logged signal asked for has none. Nothing was run."""


class NotAcceleratedWarning(NnpidCosimError, UserWarning):
    """``mode="auto"`` runs a diagram in normal mode; the message says why (the blocks
    without a symbolic form, by name). A note, not an error (issued with ``warnings.warn``);
    under the project's root like every exception class of the package."""


class SimulationError(BlockError):
    """A block failed during a run.

    Attributes
    ----------
    block : str
        Name of the block in the diagram.
    port : str or None
        The port concerned, when there is one.
    time : float
        Simulation time (s) of the failure.
    phase : str
        ``"initialize"``, ``"outputs"``, ``"step"`` or ``"terminate"``.
    result : SimulationResult or None
        The samples computed before the failure (``result.complete`` is False).
    """

    def __init__(
        self,
        message: str,
        *,
        block: str,
        time: float,
        phase: str,
        port: str | None = None,
        result: SimulationResult | None = None,
    ) -> None:
        super().__init__(message)
        self.block = block
        self.port = port
        self.time = time
        self.phase = phase
        self.result = result

    def to_dict(self) -> dict[str, Any]:
        """The error as plain data (JSON-ready): what failed, where and when.

        Keys: ``error`` (the class name), ``message``, ``block``, ``port``, ``phase``,
        ``time_s``, ``cause`` (the class name of the block's own exception, if any),
        ``samples`` (rows of the partial result), ``last_time_s`` (its last sample time) and,
        for the subclasses, ``source`` / ``value`` or ``check``.
        """
        cause = self.__cause__
        result = self.result
        samples = 0 if result is None else len(result.time)
        return {
            "error": type(self).__name__,
            "message": str(self),
            "block": self.block,
            "port": self.port,
            "phase": self.phase,
            "time_s": float(self.time),
            "cause": None if cause is None else type(cause).__name__,
            "samples": samples,
            "last_time_s": float(result.time[-1]) if samples else None,
        }


class NonFiniteSignalError(SimulationError):
    """A NaN or Inf arrived at a block input; ``source`` names the output it came from."""

    def __init__(self, message: str, *, source: str, value: np.ndarray, **kwargs: Any) -> None:
        super().__init__(message, **kwargs)
        self.source = source
        self.value = value

    def to_dict(self) -> dict[str, Any]:
        record = super().to_dict()
        record["source"] = self.source
        record["value"] = [float(v) if math.isfinite(v) else repr(float(v)) for v in self.value]
        return record


class DivergenceError(SimulationError):
    """A check registered with :meth:`Diagram.watch` reported a problem after a block's step.

    ``check`` is the check's message (what diverged, e.g. a controller's weights); ``time``
    is the end of the step after which the block's state was found bad.
    """

    def __init__(self, message: str, *, check: str, **kwargs: Any) -> None:
        super().__init__(message, **kwargs)
        self.check = check

    def to_dict(self) -> dict[str, Any]:
        record = super().to_dict()
        record["check"] = self.check
        return record


def run_status_of(failure: BaseException) -> RunStatus:
    """The status of a run stopped by ``failure``: ``diverged`` for a non-finite signal
    (:class:`NonFiniteSignalError`) or a divergence check (:class:`DivergenceError`),
    ``failed`` for any other failure."""
    if isinstance(failure, (NonFiniteSignalError, DivergenceError)):
        return RunStatus.DIVERGED
    return RunStatus.FAILED


#: A divergence check: called with the block after each of its steps; returns None while
#: the block is sound, else a message saying what went wrong.
WatchCheck = Callable[[Block], "str | None"]


def _time_str(t: float) -> str:
    return f"t = {t:.9g} s"
