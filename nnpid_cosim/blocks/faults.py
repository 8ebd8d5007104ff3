"""Faults the plant can meet, as blocks: a sensor dropout, a stuck actuator, a payload change.

Each fault acts over a time window ``[start, start + duration)`` (``duration`` may be
``inf``: the fault lasts to the end of the run). Window edges are compared with the sample
time up to rounding (:func:`~nnpid_cosim.blocks._util.time_reached`), so a fault placed on a
sample starts at exactly that sample.

- :class:`SensorDropout` sits between a sensor and the controller: during the window the
  measurement is frozen at its value at ``start`` (a sensor that stops updating);
- :class:`StuckActuator` sits between the controller and the plant: during the window the
  selected drive commands are stuck at ``value`` (by default the +5 V limit);
- :class:`PayloadChange` is a source of the payload (kg) for
  :class:`~nnpid_cosim.blocks.arm.ArmPlantBlock` built with ``payload_input=True``: the
  payload jumps from ``initial`` to ``payload`` at ``time`` (an object picked up or dropped).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from nnpid_cosim.constants import U_MAX

from ._util import as_vector, check_width, time_reached
from .base import Block, Port

if TYPE_CHECKING:
    from .symbolic_step import SymbolicStep

__all__ = ["PayloadChange", "SensorDropout", "StuckActuator", "fault_window"]


def fault_window(start: float, duration: float, name: str) -> tuple[float, float]:
    """Return ``(start, end)`` (s) of a fault window after checking the two numbers.

    ``start`` must be finite, ``duration`` > 0 (``inf`` allowed); ValueError naming the block
    and the accepted values otherwise.
    """
    for label, value in (("start", start), ("duration", duration)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
            raise ValueError(f"{name} {label} must be a number of seconds, got {value!r}")
    if not math.isfinite(start):
        raise ValueError(f"{name} start must be a finite time (s), got {start!r}")
    if math.isnan(duration) or duration <= 0:
        raise ValueError(f"{name} duration must be > 0 s (inf: to the end), got {duration!r}")
    return float(start), float(start) + float(duration)


def _channels(channels: Sequence[int] | None, width: int, name: str) -> np.ndarray:
    """Boolean mask of the 1-based ``channels`` (all when None)."""
    mask = np.zeros(width, dtype=bool)
    if channels is None:
        mask[:] = True
        return mask
    chosen = [channels] if isinstance(channels, (int, np.integer)) else list(channels)
    if not chosen:
        raise ValueError(f"{name} channels must name at least one element (1..{width})")
    for c in chosen:
        if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or not 1 <= c <= width:
            raise ValueError(
                f"{name} channels are 1-based element numbers in 1..{width}, got {channels!r}"
            )
        mask[int(c) - 1] = True
    return mask


def _window(block: _WindowFault) -> np.ndarray:
    """``[start, end]`` thresholds of a fault window (``active(t)`` of the block) for its
    symbolic form."""
    from .symbolic_util import _time_threshold

    return np.array([_time_threshold(block.start), _time_threshold(block.end)])


def _symbolic_active(t: Any, p: Any) -> Any:
    """``active(t)`` on symbols, with ``p[:2]`` the thresholds of :func:`_window`."""
    import casadi as ca

    return ca.logic_and(t >= p[0], ca.logic_not(t >= p[1]))


class _WindowFault(Block):
    """Shared plumbing: the window, the channel mask, ``u`` in and ``y`` out."""

    direct_feedthrough = True

    def __init__(
        self,
        start: float,
        duration: float,
        width: int,
        channels: Sequence[int] | None,
        unit: str,
        what: str,
    ) -> None:
        name = type(self).__name__
        self.start, self.end = fault_window(start, duration, name)
        self.width = check_width(width, f"{name} width")
        self.mask = _channels(channels, self.width, name)
        self.input_ports = {"u": Port(self.width, unit, f"{what} (healthy)")}
        self.output_ports = {"y": Port(self.width, unit, f"{what} (with the fault)")}

    def active(self, t: float) -> bool:
        """Whether the fault acts at the sample time ``t`` (s)."""
        return time_reached(t, self.start) and not time_reached(t, self.end)


class SensorDropout(_WindowFault):
    """A measurement frozen for a period (a sensor that stops updating).

    Parameters
    ----------
    start : float
        Start of the dropout (s).
    duration : float
        Length of the dropout (s), > 0; ``inf`` for a sensor that never recovers.
    width : int
        Port width (4 for the arm's joint angles). Default 1.
    channels : sequence of int, optional
        The elements that drop out, 1-based (default all): ``[2]`` freezes joint 2 only.
    unit : str
        Unit of the measurement; default ``""``: inherited from the wire.

    Ports
    -----
    in ``u`` [width] (unit): the healthy measurement; out ``y`` [width] (unit): what the
    controller receives.

    States: ``held`` [width], the measurement at ``start``. Maths: ``y(t) = u(start)`` on
    the chosen channels for ``start <= t < start + duration``, ``y(t) = u(t)`` otherwise.
    Direct feedthrough; ``outputs`` is pure (the held value is taken in ``step``).
    """

    def __init__(
        self,
        start: float,
        duration: float,
        *,
        width: int = 1,
        channels: Sequence[int] | None = None,
        unit: str = "",
    ) -> None:
        super().__init__(start, duration, width, channels, unit, "measurement")
        self._held: np.ndarray | None = None

    def initialize(self, t0: float) -> None:
        self._held = None

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        u = inputs["u"]
        if self._held is None or not self.active(t):
            return {"y": u}
        return {"y": np.where(self.mask, self._held, u)}

    def step(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> None:
        if not self.active(t):
            self._held = None
        elif self._held is None:
            self._held = np.array(inputs["u"], dtype=float)

    symbolic_methods = ("initialize", "outputs", "step", "active")

    def symbolic_step(self, h: float, *, inline: bool = False) -> SymbolicStep:
        """The accelerated form: state ``[holding (0 or 1), held value]`` (``_held``, None
        or an array), ``p`` the window's thresholds."""
        import casadi as ca

        from .symbolic_step import SymbolicStep
        from .symbolic_util import _select

        mask = tuple(bool(m) for m in self.mask)
        w = len(mask)
        held = self._held
        x0 = np.zeros(1 + w) if held is None else np.concatenate([[1.0], held])

        def outputs(t, x, p, ins, tab):
            hold, u = ca.logic_and(x[0] == 1, _symbolic_active(t, p)), ins["u"]
            y = [_select(hold, x[1 + i], u[i]) if m else u[i] for i, m in enumerate(mask)]
            return {"y": ca.vertcat(*y)}

        def update(t, x, p, ins, tab):
            start = ca.vertcat(1.0, ins["u"])
            new = _select(x[0] == 1, x, start)
            return _select(_symbolic_active(t, p), new, ca.MX.zeros(1 + w)), None

        def set_state(x):
            self._held = None if x[0] == 0 else np.array(x[1:], dtype=float)

        return SymbolicStep(("SensorDropout", mask), x0, _window(self), outputs, update,
                            set_state=set_state)  # fmt: skip


class StuckActuator(_WindowFault):
    """Drive commands stuck at a value (by default the +5 V limit) for a period.

    Parameters
    ----------
    start : float
        Start of the fault (s).
    duration : float
        Length (s), > 0; ``inf`` for an actuator that stays stuck.
    value : float or sequence of float
        The stuck command, one for all channels or one per channel (V); default 5.0, the
        drive's limit (use -5.0 for the other rail).
    width : int
        Port width (4 for the arm). Default 1.
    channels : sequence of int, optional
        The stuck elements, 1-based (default all): ``[3]`` for joint 3 only.
    unit : str
        Unit of the command (default ``"V"``).

    Ports
    -----
    in ``u`` [width] (unit): the controller's command; out ``y`` [width] (unit): what the
    actuator applies.

    States: none. Maths: ``y(t) = value`` on the chosen channels for
    ``start <= t < start + duration``, ``y(t) = u(t)`` otherwise. Direct feedthrough.
    """

    def __init__(
        self,
        start: float,
        duration: float,
        value: float | Sequence[float] = U_MAX,
        *,
        width: int = 1,
        channels: Sequence[int] | None = None,
        unit: str = "V",
    ) -> None:
        super().__init__(start, duration, width, channels, unit, "actuator command")
        self.value = as_vector(value, self.width, "StuckActuator value")

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        u = inputs["u"]
        if not self.active(t):
            return {"y": u}
        return {"y": np.where(self.mask, self.value, u)}

    symbolic_methods = ("initialize", "outputs", "step", "active")

    def symbolic_step(self, h: float, *, inline: bool = False) -> SymbolicStep:
        """The accelerated form: the masked channels switched to ``value`` inside the
        window, ``p = [window thresholds, value]``."""
        import casadi as ca

        from .symbolic_step import SymbolicStep
        from .symbolic_util import _select

        mask = tuple(bool(m) for m in self.mask)

        def outputs(t, x, p, ins, tab):
            active, u = _symbolic_active(t, p), ins["u"]
            y = [_select(active, p[2 + i], u[i]) if m else u[i] for i, m in enumerate(mask)]
            return {"y": ca.vertcat(*y)}

        return SymbolicStep(("StuckActuator", mask), np.zeros(0),
                            np.concatenate([_window(self), self.value]), outputs)  # fmt: skip


class PayloadChange(Block):
    """The payload at the arm's tip (kg), changing once during the run.

    Connect ``y`` to the ``payload`` input of an
    :class:`~nnpid_cosim.blocks.arm.ArmPlantBlock` built with ``payload_input=True``.

    Parameters
    ----------
    time : float
        Instant of the change (s).
    payload : float
        Payload from ``time`` on (kg), in the plant's accepted range [0, 50] kg.
    initial : float
        Payload before ``time`` (kg). Default 0.

    Ports
    -----
    out ``y`` [1] (kg): the payload.

    States: none. Maths: ``y(t) = initial`` for ``t < time``, ``payload`` for ``t >= time``.
    """

    input_ports: Mapping[str, Port] = {}
    output_ports = {"y": Port(1, "kg", "payload at the tip")}

    def __init__(self, time: float, payload: float, initial: float = 0.0) -> None:
        from nnpid_cosim.plants.checks import check_payload

        if isinstance(time, bool) or not isinstance(time, (int, float)) or not math.isfinite(time):
            raise ValueError(f"PayloadChange time must be a finite number of seconds, got {time!r}")
        for label, value in (("payload", payload), ("initial", initial)):
            check_payload(f"PayloadChange {label}", value)
        self.time = float(time)
        self.payload = float(payload)
        self.initial = float(initial)
        self._before = np.array([self.initial])
        self._after = np.array([self.payload])

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        return {"y": self._after if time_reached(t, self.time) else self._before}
