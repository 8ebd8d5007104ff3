"""Reference trajectories: a quintic point-to-point move and a sine about an offset.

Two source blocks (no inputs, no state, no direct feedthrough; the output is a function of
``t`` alone) and, for scenarios, the frozen specifications that build them from a run's
initial pose ``q0`` and target ``q_ref`` (rad):

- :class:`QuinticReference` / :class:`QuinticMove`: the rest-to-rest fifth-degree
  polynomial from ``q_start`` to ``q_end`` over ``duration``, zero velocity and acceleration
  at both ends;
- :class:`SineReference` / :class:`SineWave`: ``offset + amplitude sin(2 pi f (t - start))``
  from ``start`` on (``offset`` before);
- :class:`StepSequence`: steps back and forth, ``q_ref`` and ``q0`` in turn, each held for
  ``hold`` s (a :class:`~nnpid_cosim.blocks.sources.Pulse` train).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ._util import as_vector, common_width
from .base import Block, Port

__all__ = [
    "QuinticReference",
    "SineReference",
    "QuinticMove",
    "SineWave",
    "StepSequence",
    "quintic_profile",
]

ArrayLike = float | Sequence[float] | np.ndarray


def _finite(value: float, name: str, *, positive: bool = False) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value) or (positive and value <= 0):
        need = "finite and > 0" if positive else "finite"
        raise ValueError(f"{name} must be {need}, got {value!r}")
    return value


def quintic_profile(tau: float) -> tuple[float, float, float]:
    """The normalised rest-to-rest quintic and its first two derivatives.

    .. math::

        s(\\tau) = 10\\tau^3 - 15\\tau^4 + 6\\tau^5,\\quad
        s'(\\tau) = 30\\tau^2(1-\\tau)^2,\\quad
        s''(\\tau) = 60\\tau(1-\\tau)(1-2\\tau),

    for :math:`\\tau \\in [0, 1]` (clipped outside): s(0) = 0, s(1) = 1 and s', s'' vanish
    at both ends. ``tau`` is dimensionless (time / duration).
    """
    tau = min(max(float(tau), 0.0), 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return s, ds, dds


class QuinticReference(Block):
    """A rest-to-rest quintic move from ``q_start`` to ``q_end``.

    Parameters
    ----------
    q_start, q_end : float or sequence of float
        Start and end values (the output's unit, rad for joint angles); scalars or lists of
        one common length (the port width).
    start : float
        Start of the move (s).
    duration : float
        Length of the move T (s), > 0.
    unit : str
        Unit of the output.

    Ports
    -----
    out ``y`` [width] (unit): the reference.

    States: none. Maths: ``y(t) = q_start + (q_end - q_start) s((t - start) / T)`` with the
    quintic ``s`` of :func:`quintic_profile` (``q_start`` before ``start``, ``q_end`` after
    ``start + T``).
    """

    def __init__(
        self,
        q_start: ArrayLike,
        q_end: ArrayLike,
        *,
        start: float = 0.0,
        duration: float = 1.0,
        unit: str = "rad",
    ) -> None:
        width = common_width("QuinticReference", q_start=q_start, q_end=q_end)
        self.q_start = as_vector(q_start, width, "QuinticReference q_start")
        self.q_end = as_vector(q_end, width, "QuinticReference q_end")
        self.start = _finite(start, "QuinticReference start (s)")
        self.duration = _finite(duration, "QuinticReference duration (s)", positive=True)
        self._delta = self.q_end - self.q_start
        self.input_ports: dict[str, Port] = {}
        self.output_ports = {"y": Port(width, unit, "quintic point-to-point reference")}

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        s, _, _ = quintic_profile((t - self.start) / self.duration)
        return {"y": self.q_start + self._delta * s}


class SineReference(Block):
    """A sine about an offset, switched on at ``start``.

    Parameters
    ----------
    offset : float or sequence of float
        Centre of the oscillation (the output's unit, rad for joint angles).
    amplitude : float or sequence of float
        Amplitude A (same unit), one per element or a scalar.
    frequency : float
        Frequency f (Hz), > 0.
    start : float
        Switch-on time t0 (s); the output is ``offset`` before.
    unit : str
        Unit of the output.

    Ports
    -----
    out ``y`` [width] (unit): the reference.

    States: none. Maths: ``y(t) = offset + A sin(2 pi f (t - t0))`` for ``t >= t0``, else
    ``offset`` (continuous at ``t0``; the velocity jumps to ``2 pi f A`` there).
    """

    def __init__(
        self,
        offset: ArrayLike,
        amplitude: ArrayLike,
        frequency: float,
        *,
        start: float = 0.0,
        unit: str = "rad",
    ) -> None:
        width = common_width("SineReference", offset=offset, amplitude=amplitude)
        self.offset = as_vector(offset, width, "SineReference offset")
        self.amplitude = as_vector(amplitude, width, "SineReference amplitude")
        self.frequency = _finite(frequency, "SineReference frequency (Hz)", positive=True)
        self.start = _finite(start, "SineReference start (s)")
        self._omega = 2.0 * math.pi * self.frequency
        self.input_ports: dict[str, Port] = {}
        self.output_ports = {"y": Port(width, unit, "sinusoidal reference")}

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        phase = self._omega * max(t - self.start, 0.0)
        return {"y": self.offset + self.amplitude * math.sin(phase)}


@dataclass(frozen=True)
class QuinticMove:
    """Scenario reference: a quintic move from the initial pose ``q0`` to ``q_ref``.

    Parameters
    ----------
    duration : float
        Length of the move (s), > 0.
    start : float
        Start of the move (s).
    """

    duration: float = 1.0
    start: float = 0.0

    def __post_init__(self) -> None:
        _finite(self.duration, "QuinticMove duration (s)", positive=True)
        _finite(self.start, "QuinticMove start (s)")

    def block(self, q0: Sequence[float], q_ref: Sequence[float]) -> QuinticReference:
        """The reference block for a run from ``q0`` to ``q_ref`` (rad)."""
        return QuinticReference(q0, q_ref, start=self.start, duration=self.duration)


@dataclass(frozen=True)
class SineWave:
    """Scenario reference: a sine of the same amplitude on every joint about ``q_ref``.

    Parameters
    ----------
    amplitude_deg : float
        Amplitude (deg), > 0.
    frequency : float
        Frequency (Hz), > 0.
    start : float
        Switch-on time (s).
    """

    amplitude_deg: float = 10.0
    frequency: float = 0.5
    start: float = 0.0

    def __post_init__(self) -> None:
        _finite(self.amplitude_deg, "SineWave amplitude_deg (deg)", positive=True)
        _finite(self.frequency, "SineWave frequency (Hz)", positive=True)
        _finite(self.start, "SineWave start (s)")

    def block(self, q0: Sequence[float], q_ref: Sequence[float]) -> SineReference:
        """The reference block: a sine about ``q_ref`` (rad); ``q0`` is not used."""
        amplitude = math.radians(self.amplitude_deg)
        return SineReference(q_ref, amplitude, self.frequency, start=self.start)


@dataclass(frozen=True)
class StepSequence:
    """Scenario reference: ``moves`` steps back and forth, q0 -> q_ref -> q0 -> ...

    Parameters
    ----------
    hold : float
        Time each target is held (s), > 0: move i (1-based) runs over
        ``[(i - 1) hold, i hold)``, towards ``q_ref`` for odd i and back to ``q0`` for even i.
    moves : int
        Number of moves, >= 1; a run of ``moves * hold`` s sees them all.
    """

    hold: float = 1.5
    moves: int = 5

    def __post_init__(self) -> None:
        _finite(self.hold, "StepSequence hold (s)", positive=True)
        if isinstance(self.moves, bool) or not isinstance(self.moves, int) or self.moves < 1:
            raise ValueError(f"StepSequence moves must be an integer >= 1, got {self.moves!r}")

    def block(self, q0: Sequence[float], q_ref: Sequence[float]) -> Block:
        """The reference block: a pulse train (rad), ``q_ref`` on the odd moves, ``q0`` on
        the even ones."""
        from .sources import Pulse

        return Pulse(
            np.asarray(q_ref, dtype=float), 0.0, self.hold, period=2.0 * self.hold,
            baseline=np.asarray(q0, dtype=float), unit="rad",
        )  # fmt: skip
