"""Source blocks: constants, steps, pulses and the joint-torque disturbance.

Sources have no inputs, no state and no direct feedthrough; their output at ``t`` is a
function of ``t`` alone. Switching instants are compared with the sample time so that an
event placed on a sample is applied at exactly that sample (no slewing over several steps,
no one-step lag from floating-point rounding; see :func:`~nnpid_cosim.blocks._util.time_reached`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from nnpid_cosim.constants import N_JOINTS

from ._util import TIME_TOLERANCE, as_vector, check_width, common_width, time_reached
from .base import Block, Port

if TYPE_CHECKING:
    from .symbolic_step import SymbolicStep

__all__ = ["Constant", "Step", "Pulse", "TorquePulse"]

ArrayLike = float | Sequence[float] | np.ndarray


class Constant(Block):
    """A constant signal.

    Parameters
    ----------
    value : float or sequence of float
        The output value; its length sets the port width.
    unit : str
        Unit of the output.

    Ports
    -----
    out ``y`` [width] (unit): ``value`` at every sample.

    States: none. Maths: ``y(t) = value``.

    The master reads the output once per run, at ``t0``, and holds it for every sample
    (:attr:`constant_outputs`); change ``value`` between runs, not during one.
    """

    def __init__(self, value: ArrayLike = 0.0, *, unit: str = "1") -> None:
        self.value = as_vector(value, None, "Constant value")
        self.input_ports: dict[str, Port] = {}
        self.output_ports = {"y": Port(self.value.size, unit, "constant value")}
        self._out = {"y": self.value}

    @property
    def constant_outputs(self) -> bool:
        """True: the outputs are the same at every sample, so the master calls
        :meth:`outputs` at ``t0`` only (False for a subclass that overrides it)."""
        return type(self).outputs is Constant.outputs

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        return self._out

    symbolic_methods = ("initialize", "outputs", "step")

    def symbolic_step(self, h: float, *, inline: bool = False) -> SymbolicStep:
        """The accelerated form: the value is the parameter vector ``p``."""
        from .symbolic_step import SymbolicStep

        w = self.value.size
        return SymbolicStep(("Constant", w), np.zeros(0), self.value.copy(),
                            lambda t, x, p, ins, tab: {"y": p})  # fmt: skip


class Step(Block):
    """A step from ``initial`` to ``final`` at ``time``.

    Parameters
    ----------
    time : float
        Switching instant (s). A sample at ``time`` (up to rounding) already has ``final``.
    initial, final : float or sequence of float
        Values before and from ``time`` on; scalars or lists of one common length (the
        port width; a scalar is repeated).
    unit : str
        Unit of the output.

    Ports
    -----
    out ``y`` [width] (unit): the step.

    States: none. Maths: ``y(t) = initial`` for ``t < time``, ``final`` for ``t >= time``.
    """

    def __init__(
        self,
        time: float = 0.0,
        initial: ArrayLike = 0.0,
        final: ArrayLike = 1.0,
        *,
        unit: str = "1",
    ) -> None:
        if not math.isfinite(time):
            raise ValueError(f"Step time must be finite (s), got {time!r}")
        width = common_width("Step", initial=initial, final=final)
        self.time = float(time)
        self.initial = as_vector(initial, width, "Step initial")
        self.final = as_vector(final, width, "Step final")
        self.input_ports: dict[str, Port] = {}
        self.output_ports = {"y": Port(width, unit, "step signal")}
        self._before = {"y": self.initial}
        self._after = {"y": self.final}

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        return self._after if time_reached(t, self.time) else self._before

    symbolic_methods = ("initialize", "outputs", "step")

    def symbolic_step(self, h: float, *, inline: bool = False) -> SymbolicStep:
        """The accelerated form: ``p = [threshold of time, initial, final]``, the output
        selected by ``t >= threshold`` (:func:`~._util.time_reached`)."""
        from .symbolic_step import SymbolicStep
        from .symbolic_util import _select, _time_threshold

        w = self.initial.size
        p = np.concatenate([[_time_threshold(self.time)], self.initial, self.final])

        def outputs(t, x, p, ins, tab):
            return {"y": _select(t >= p[0], p[1 + w : 1 + 2 * w], p[1 : 1 + w])}

        return SymbolicStep(("Step", w), np.zeros(0), p, outputs)


class Pulse(Block):
    """A rectangular pulse, or a train of pulses.

    Parameters
    ----------
    amplitude : float or sequence of float
        Value during a pulse (one per element, or a scalar).
    start : float
        Start of the first pulse (s).
    duration : float
        Length of each pulse (s), > 0. With a step h, a pulse covers
        ``round(duration / h)`` samples when ``start`` and ``duration`` are multiples of h.
    period : float or None
        Repetition period (s, > duration) for a pulse train; None for a single pulse.
    baseline : float or sequence of float
        Value outside the pulses.
    unit : str
        Unit of the output.

    Ports
    -----
    out ``y`` [width] (unit).

    States: none. Maths: ``y(t) = amplitude`` if ``start + j*period <= t < start + j*period
    + duration`` for some integer ``j >= 0`` (only ``j = 0`` without a period), else
    ``baseline``.
    """

    def __init__(
        self,
        amplitude: ArrayLike = 1.0,
        start: float = 0.0,
        duration: float = 1.0,
        *,
        period: float | None = None,
        baseline: ArrayLike = 0.0,
        unit: str = "1",
    ) -> None:
        if not (math.isfinite(start) and math.isfinite(duration)) or duration <= 0:
            raise ValueError(
                f"Pulse start must be finite and duration > 0 (s), got start={start!r}, "
                f"duration={duration!r}"
            )
        if period is not None and not (math.isfinite(period) and period > duration):
            raise ValueError(
                f"Pulse period must be None or > duration = {duration!r} s, got {period!r}"
            )
        width = common_width("Pulse", amplitude=amplitude, baseline=baseline)
        self.amplitude = as_vector(amplitude, width, "Pulse amplitude")
        self.baseline = as_vector(baseline, width, "Pulse baseline")
        self.start = float(start)
        self.duration = float(duration)
        self.period = None if period is None else float(period)
        self.input_ports: dict[str, Port] = {}
        self.output_ports = {"y": Port(width, unit, "pulse signal")}
        self._on = {"y": self.amplitude}
        self._off = {"y": self.baseline}

    def is_on(self, t: float) -> bool:
        """Whether the pulse is high at the sample time ``t`` (s)."""
        if not time_reached(t, self.start):
            return False
        begin = self.start
        if self.period is not None:
            tol = TIME_TOLERANCE * max(1.0, abs(t))
            begin += math.floor((t - self.start + tol) / self.period) * self.period
        return not time_reached(t, begin + self.duration)

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        return self._on if self.is_on(t) else self._off

    symbolic_methods = ("initialize", "outputs", "step", "is_on")

    def symbolic_step(self, h: float, *, inline: bool = False) -> SymbolicStep:
        """The accelerated form: :meth:`is_on` on symbols (the same floating-point
        operations), ``p = [start, duration, period or 0, amplitude, baseline]``."""
        import casadi as ca

        from .symbolic_step import SymbolicStep
        from .symbolic_util import _reached, _select

        w = self.amplitude.size
        periodic = self.period is not None
        p = np.concatenate(
            [[self.start, self.duration, self.period or 0.0], self.amplitude, self.baseline]
        )

        def outputs(t, x, p, ins, tab):
            start, duration, period = p[0], p[1], p[2]
            begin = start
            if periodic:
                tol = TIME_TOLERANCE * ca.fmax(1.0, ca.fabs(t))
                begin = start + ca.floor((t - start + tol) / period) * period
            on = ca.logic_and(_reached(t, start), ca.logic_not(_reached(t, begin + duration)))
            return {"y": _select(on, p[3 : 3 + w], p[3 + w : 3 + 2 * w])}

        return SymbolicStep(("Pulse", w, periodic), np.zeros(0), p, outputs)


class TorquePulse(Pulse):
    """An external joint-torque disturbance: a torque pulse on every joint.

    The default is the paper's "instantaneous noise at 2 s" as this project defines it:
    -10 N m on each of the 4 joints from t = 2.0 s for 50 ms. Connect ``y`` to the plant's
    ``tau_d`` input.

    Parameters
    ----------
    amplitude : float or sequence of float
        Torque during the pulse (N m), a scalar for every joint or one per joint.
    start : float
        Start time (s).
    duration : float
        Length of the pulse (s).
    width : int
        Number of joints (when ``amplitude`` is a scalar).

    Ports
    -----
    out ``y`` [width] (N m): the disturbance torque at the joints.

    States: none. Maths: ``y(t) = amplitude`` for ``start <= t < start + duration``, else 0.
    """

    def __init__(
        self,
        amplitude: ArrayLike = -10.0,
        start: float = 2.0,
        duration: float = 0.05,
        *,
        width: int = N_JOINTS,
    ) -> None:
        width = check_width(width, "TorquePulse width")
        amp = as_vector(amplitude, None if np.ndim(amplitude) else width, "TorquePulse amplitude")
        super().__init__(amp, start, duration, baseline=np.zeros(amp.size), unit="N m")
        self.output_ports = {"y": Port(amp.size, "N m", "disturbance torque at the joints")}
