"""Waveform sources: ``Sine``, ``Ramp``, ``Chirp`` and ``RepeatingSequence``.

Sources in the sense of :mod:`.sources`: no inputs, no state, no direct feedthrough, the
output at ``t`` a function of ``t`` alone; vector-valued where a parameter is a list (one
element per output element, scalars repeated). Each defines its own symbolic form
(:meth:`symbolic_step`) for the accelerated mode: Sine, Ramp and Chirp as CasADi
expressions of ``t``, RepeatingSequence as its samples tabulated before the loop by its own
:meth:`outputs` (the same numbers as the normal mode).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ._util import as_vector, common_width
from .base import Block, Port

__all__ = ["Sine", "Ramp", "Chirp", "RepeatingSequence", "tabulated_step"]

ArrayLike = float | Sequence[float] | np.ndarray


def _finite(value: float, name: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(value) or (positive and value <= 0):
        raise ValueError(
            f"{name} must be a finite number{' > 0' if positive else ''}, got {value!r}"
        )
    return float(value)


def _form(key: tuple, p: np.ndarray, outputs: Any) -> Any:
    from .symbolic_step import SymbolicStep

    return SymbolicStep(key, np.zeros(0), np.asarray(p, dtype=float), outputs)


def tabulated_step(block: Block, key: str) -> Any:
    """The symbolic form of a source whose samples are computed by its own ``outputs`` for
    every sample before the accelerated loop and read from a table (exactly the normal
    mode's numbers)."""
    from .symbolic_step import SymbolicStep

    ports = [(name, port.width) for name, port in block.output_ports.items()]
    width = sum(w for _, w in ports)

    def table(times: np.ndarray) -> np.ndarray:
        out = np.empty((len(times), width))
        for j, t in enumerate(times.tolist()):
            values, i = block.outputs(t, None), 0
            for name, w in ports:
                out[j, i : i + w] = values[name]
                i += w
        return out

    def outputs(t, x, p, ins, tab):
        out, i = {}, 0
        for name, w in ports:
            out[name] = tab[i : i + w]
            i += w
        return out

    return SymbolicStep((key, tuple(ports)), np.zeros(0), np.zeros(0), outputs,
                        table_width=width, table=table)  # fmt: skip


class Sine(Block):
    """A sine wave (Simulink's Sine Wave, time based).

    Parameters
    ----------
    amplitude : float or sequence of float
        Amplitude A (the output's unit).
    frequency : float or sequence of float
        Frequency f (Hz), > 0 (Simulink's is in rad/s: f = omega / (2 pi)).
    phase : float or sequence of float
        Phase phi (rad).
    bias : float or sequence of float
        Offset b (the output's unit).
    unit : str
        Unit of the output.

    Ports
    -----
    out ``y`` [width] (unit).

    States: none. Maths: ``y(t) = b + A sin(2 pi f t + phi)``.
    """

    def __init__(
        self,
        amplitude: ArrayLike = 1.0,
        frequency: ArrayLike = 1.0,
        phase: ArrayLike = 0.0,
        bias: ArrayLike = 0.0,
        *,
        unit: str = "1",
    ) -> None:
        w = common_width("Sine", amplitude=amplitude, frequency=frequency, phase=phase, bias=bias)
        self.amplitude = as_vector(amplitude, w, "Sine amplitude")
        self.frequency = as_vector(frequency, w, "Sine frequency (Hz)")
        if np.any(self.frequency <= 0):
            raise ValueError(f"Sine frequency must be > 0 (Hz), got {frequency!r}")
        self.phase = as_vector(phase, w, "Sine phase (rad)")
        self.bias = as_vector(bias, w, "Sine bias")
        self.input_ports: dict[str, Port] = {}
        self.output_ports = {"y": Port(w, unit, "sine wave")}

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        return {
            "y": self.bias + self.amplitude * np.sin(2.0 * np.pi * self.frequency * t + self.phase)
        }

    def symbolic_step(self, h: float, *, inline: bool = False) -> Any:
        """The accelerated form: the same expression in CasADi."""
        import casadi as ca

        w = self.amplitude.size
        p = np.concatenate([self.amplitude, self.frequency, self.phase, self.bias])

        def outputs(t, x, p, ins, tab):
            a, f, phi, b = p[:w], p[w : 2 * w], p[2 * w : 3 * w], p[3 * w :]
            return {"y": b + a * ca.sin(2.0 * np.pi * f * t + phi)}

        return _form(("Sine", w), p, outputs)


class Ramp(Block):
    """A ramp that starts at ``start`` (Simulink's Ramp).

    Parameters
    ----------
    slope : float or sequence of float
        Slope s (the output's unit per second).
    start : float
        Start time t0 (s).
    initial : float or sequence of float
        Output before the start, y0 (the output's unit).
    unit : str
        Unit of the output.

    Ports
    -----
    out ``y`` [width] (unit).

    States: none. Maths: ``y(t) = y0 + s max(0, t - t0)``.
    """

    def __init__(
        self,
        slope: ArrayLike = 1.0,
        start: float = 0.0,
        initial: ArrayLike = 0.0,
        *,
        unit: str = "1",
    ) -> None:
        w = common_width("Ramp", slope=slope, initial=initial)
        self.slope = as_vector(slope, w, "Ramp slope")
        self.start = _finite(start, "Ramp start (s)")
        self.initial = as_vector(initial, w, "Ramp initial")
        self.input_ports: dict[str, Port] = {}
        self.output_ports = {"y": Port(w, unit, "ramp")}

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        return {"y": self.initial + self.slope * max(0.0, t - self.start)}

    def symbolic_step(self, h: float, *, inline: bool = False) -> Any:
        """The accelerated form: the same expression in CasADi."""
        import casadi as ca

        w = self.slope.size
        p = np.concatenate([self.slope, self.initial, [self.start]])

        def outputs(t, x, p, ins, tab):
            return {"y": p[w : 2 * w] + p[:w] * ca.fmax(0.0, t - p[2 * w])}

        return _form(("Ramp", w), p, outputs)


class Chirp(Block):
    """A linear chirp: a sine whose frequency sweeps from ``f0`` at ``start`` to ``f1`` at
    ``start + duration`` and goes on sweeping after (Simulink's Chirp Signal).

    Parameters
    ----------
    amplitude : float or sequence of float
        Amplitude A (the output's unit).
    f0, f1 : float
        Frequencies (Hz) at the start and at ``start + duration``, > 0.
    duration : float
        The sweep's target time T (s), > 0.
    start : float
        Start time t0 (s); the output is 0 before.
    unit : str
        Unit of the output.

    Ports
    -----
    out ``y`` [width] (unit).

    States: none. Maths: with ``tau = max(0, t - t0)`` and ``k = (f1 - f0) / T``,
    ``y(t) = A sin(2 pi (f0 tau + k tau^2 / 2))``: the instantaneous frequency is
    ``f0 + k tau``.
    """

    def __init__(
        self,
        amplitude: ArrayLike = 1.0,
        f0: float = 0.1,
        f1: float = 10.0,
        duration: float = 1.0,
        start: float = 0.0,
        *,
        unit: str = "1",
    ) -> None:
        self.amplitude = as_vector(amplitude, None, "Chirp amplitude")
        self.f0 = _finite(f0, "Chirp f0 (Hz)", positive=True)
        self.f1 = _finite(f1, "Chirp f1 (Hz)", positive=True)
        self.duration = _finite(duration, "Chirp duration (s)", positive=True)
        self.start = _finite(start, "Chirp start (s)")
        self.input_ports: dict[str, Port] = {}
        self.output_ports = {"y": Port(self.amplitude.size, unit, "chirp")}

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        tau = max(0.0, t - self.start)
        k = (self.f1 - self.f0) / self.duration
        return {
            "y": self.amplitude * math.sin(2.0 * math.pi * (self.f0 * tau + 0.5 * k * tau * tau))
        }

    def symbolic_step(self, h: float, *, inline: bool = False) -> Any:
        """The accelerated form: the same expression in CasADi."""
        import casadi as ca

        w = self.amplitude.size
        k = (self.f1 - self.f0) / self.duration
        p = np.concatenate([self.amplitude, [self.f0, k, self.start]])

        def outputs(t, x, p, ins, tab):
            tau = ca.fmax(0.0, t - p[w + 2])
            return {"y": p[:w] * ca.sin(2.0 * math.pi * (p[w] * tau + 0.5 * p[w + 1] * tau * tau))}

        return _form(("Chirp", w), p, outputs)


class RepeatingSequence(Block):
    """A periodic piecewise-linear signal through given points (Simulink's Repeating
    Sequence).

    Parameters
    ----------
    times : sequence of float
        Time values (s) of one period, starting at 0, nondecreasing, the last > 0: the
        period. Two equal times make a jump.
    values : sequence of float, or sequence of sequences
        Output values at ``times``: one number per time, or one row of the output's width
        per time.
    unit : str
        Unit of the output.

    Ports
    -----
    out ``y`` [width] (unit).

    States: none. Maths: with ``T = times[-1]`` and ``tau = t mod T``, ``y(t)`` is the linear
    interpolation of ``values`` at ``tau`` (the right-hand value at a jump).
    """

    def __init__(self, times: Sequence[float], values: Sequence[float] | Sequence[Sequence[float]],
                 *, unit: str = "1") -> None:  # fmt: skip
        try:
            tt = np.array(times, dtype=float)
            vv = np.array(values, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"RepeatingSequence times and values must be lists of numbers, got {times!r} "
                f"and {values!r}"
            ) from None
        if tt.ndim != 1 or tt.size < 2 or tt[0] != 0.0 or np.any(np.diff(tt) < 0) or tt[-1] <= 0:
            raise ValueError(
                "RepeatingSequence times must start at 0, be nondecreasing and end at the "
                f"period (> 0 s), got {times!r}"
            )
        vv = vv.reshape(-1, 1) if vv.ndim == 1 else vv
        if vv.ndim != 2 or vv.shape[0] != tt.size or not np.all(np.isfinite(vv)):
            raise ValueError(
                f"RepeatingSequence values must be one finite value (or row) per time: {tt.size} "
                f"times, got {values!r}"
            )
        self.times, self.values, self.period = tt, vv, float(tt[-1])
        self.input_ports: dict[str, Port] = {}
        self.output_ports = {"y": Port(vv.shape[1], unit, "repeating sequence")}

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        tau = math.fmod(t, self.period)
        tau += self.period if tau < 0 else 0.0
        j = int(np.searchsorted(self.times, tau, side="right")) - 1
        j = min(max(j, 0), self.times.size - 2)
        t_lo, t_hi = self.times[j], self.times[j + 1]
        w = 0.0 if t_hi == t_lo else (tau - t_lo) / (t_hi - t_lo)
        return {"y": self.values[j] + w * (self.values[j + 1] - self.values[j])}

    def symbolic_step(self, h: float, *, inline: bool = False) -> Any:
        """The accelerated form: the samples tabulated before the loop (:func:`tabulated_step`)."""
        return tabulated_step(self, "RepeatingSequence")
