"""Block diagrams and the fixed-step co-simulation master.

Build a diagram like a Simulink model, then run it::

    from nnpid_cosim.blocks import Step, Sum, Gain, LinearPlant
    from nnpid_cosim.diagram import Diagram

    d = Diagram(step=1e-3)
    d.add("ref", Step(time=0.5, final=1.0))
    d.add("err", Sum("+-"))
    d.add("ctl", Gain(2.0))
    d.add("plant", LinearPlant(control.tf([1.0], [0.1, 1.0])))
    d.connect("ref.y", "err.u1")
    d.connect("plant.y", "err.u2")
    d.connect("err.y", "ctl.u")
    d.connect("ctl.y", "plant.u")
    result = d.run(2.0)
    result["plant.y"]          # numpy array, one value per sample time
    result.time                # t0 + k*h, k = 0..N

Semantics (the FMI 2.0 co-simulation contract, see :mod:`nnpid_cosim.blocks.base`):

- the master advances in fixed communication steps ``h``; sample ``k`` is at
  ``t_k = t0 + k*h`` (computed, never accumulated), ``k = 0..N`` with ``t_N = t_end``;
- at every ``t_k`` the blocks' ``outputs`` are evaluated in topological order of the
  direct-feedthrough edges (Gauss-Seidel: a feedthrough block sees its upstream blocks'
  outputs at the same ``t_k``); then every block is stepped over ``[t_k, t_k + h]`` with its
  inputs at ``t_k`` held (zero-order hold); nothing is stepped after ``t_N``;
- a block with ``sample_period = T = m*h`` is called only on its ticks (``k`` a multiple of
  ``m``), with ``step(t_k, T, inputs)``; between ticks its outputs are held;
- a non-finite value (NaN, Inf) arriving at an input the block consumes stops the run with
  :class:`NonFiniteSignalError` naming the block, the port, the source and the time; a
  check registered with :meth:`Diagram.watch` that reports a problem after a block's step
  (a controller's weights diverging) stops it with :class:`DivergenceError`; every other
  exception raised by a block is wrapped in :class:`SimulationError` with the block's name,
  the phase and the time. All three carry the partial result in ``.result`` and describe
  themselves as a plain dict with :meth:`SimulationError.to_dict` (for error records);
- ``terminate()`` is called on every initialised block, also when the run fails.

Before running, :meth:`Diagram.check` refuses an inconsistent diagram with a
:class:`DiagramError` listing every problem (unknown block or port, unconnected input, input
driven twice, mismatched widths or units, sample period not a multiple of the step, t_end not
a whole number of steps, algebraic loop). A block may help with its own ports: a method
``port_hint(role, port) -> str | None`` (role ``"input"`` or ``"output"``) adds its text to the
message about an unknown port (an FMU names the variables it has).
"""

from __future__ import annotations

import csv
import math
import numbers
import re
import time as _time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .blocks.base import Block, BlockError, Port

__all__ = [
    "Connection",
    "Diagram",
    "DiagramError",
    "DivergenceError",
    "NonFiniteSignalError",
    "SimulationError",
    "SimulationResult",
]

_BLOCK_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")

#: Relative tolerance for "T is an integer multiple of h" and "t_end - t0 is N steps".
_MULTIPLE_RTOL = 1e-9


class DiagramError(ValueError):
    """The diagram is inconsistent; ``problems`` lists one message per problem."""

    def __init__(self, problems: Sequence[str]) -> None:
        self.problems = list(problems)
        if len(self.problems) == 1:
            message = self.problems[0]
        else:
            lines = "\n".join(f"  - {p}" for p in self.problems)
            message = f"the diagram has {len(self.problems)} problems:\n{lines}"
        super().__init__(message)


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


#: A divergence check: called with the block after each of its steps; returns None while
#: the block is sound, else a message saying what went wrong.
WatchCheck = Callable[[Block], "str | None"]


@dataclass(frozen=True)
class Connection:
    """A wire from the output port ``src_block.src_port`` to the input ``dst_block.dst_port``."""

    src_block: str
    src_port: str
    dst_block: str
    dst_port: str

    @property
    def source(self) -> str:
        """``"block.port"`` of the driving output."""
        return f"{self.src_block}.{self.src_port}"

    @property
    def destination(self) -> str:
        """``"block.port"`` of the driven input."""
        return f"{self.dst_block}.{self.dst_port}"

    def __str__(self) -> str:
        return f"{self.source} -> {self.destination}"


def _split_endpoint(text: str, role: str) -> tuple[str, str]:
    if not isinstance(text, str) or "." not in text:
        raise ValueError(f"{role} must be written 'block.port', got {text!r}")
    block, port = text.strip().split(".", 1)
    if not block or not port:
        raise ValueError(f"{role} must be written 'block.port', got {text!r}")
    return block, port


def _is_number(x: object) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _time_str(t: float) -> str:
    return f"t = {t:.9g} s"


#: Units that say nothing (dimensionless, or a generic block that takes any unit).
_ANY_UNIT = ("", "1")


def _unit_key(unit: str) -> str:
    """A unit's spelling normalised for comparison: ``N m``, ``N.m``, ``N*m`` are one unit,
    as are ``m/s2`` and ``m/s^2``."""
    return re.sub(r"[\s.*\u00b7]+", ".", str(unit).strip()).replace("^", "")


def _units_clash(a: str, b: str) -> bool:
    """Whether two port units are both specific and different."""
    if a in _ANY_UNIT or b in _ANY_UNIT:
        return False
    return _unit_key(a) != _unit_key(b)


# ---------------------------------------------------------------------------------------
# result
# ---------------------------------------------------------------------------------------


class SimulationResult:
    """Sampled signals of a run.

    ``result.time`` holds the sample times ``t0 + k*h`` (s); ``result["block.port"]`` the
    output port's values, an array of shape ``(len(time),)`` for a port of width 1 and
    ``(len(time), width)`` otherwise; ``result["block.port[i]"]`` the element ``i``
    (1-based, as in FMI structured names and the CSV columns).

    Attributes
    ----------
    time : numpy.ndarray
        Sample times (s).
    units : dict[str, str]
        Unit of every recorded signal.
    step : float
        Communication step h (s).
    complete : bool
        False for the partial result attached to a :class:`SimulationError`.
    wall_time : float
        Wall-clock duration of the run (s).
    """

    def __init__(
        self,
        time: np.ndarray,
        data: np.ndarray,
        columns: Mapping[str, tuple[int, int]],
        units: Mapping[str, str],
        *,
        step: float,
        complete: bool = True,
        wall_time: float = float("nan"),
    ) -> None:
        self.time = time
        self._data = data
        self._columns = dict(columns)
        self.units = dict(units)
        self.step = step
        self.complete = complete
        self.wall_time = wall_time

    @property
    def signals(self) -> list[str]:
        """Names ``"block.port"`` of the recorded signals, in diagram order."""
        return list(self._columns)

    def keys(self) -> list[str]:
        """Same as :attr:`signals`."""
        return self.signals

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in self._columns

    def __len__(self) -> int:
        return len(self.time)

    def width(self, name: str) -> int:
        """Number of elements of the signal ``name``."""
        lo, hi = self._lookup(name)
        return hi - lo

    def _lookup(self, name: str) -> tuple[int, int]:
        try:
            return self._columns[name]
        except KeyError:
            listed = ", ".join(self._columns) or "none"
            raise KeyError(f"no recorded signal {name!r}; recorded: {listed}") from None

    def __getitem__(self, name: str) -> np.ndarray:
        match = re.fullmatch(r"(.+)\[(\d+)\]", name) if name not in self._columns else None
        if match:
            base, index = match.group(1), int(match.group(2))
            lo, hi = self._lookup(base)
            if not 1 <= index <= hi - lo:
                raise KeyError(f"{name!r}: {base} has elements 1..{hi - lo} (1-based)")
            return self._data[:, lo + index - 1]
        lo, hi = self._lookup(name)
        return self._data[:, lo] if hi - lo == 1 else self._data[:, lo:hi]

    def column_names(self, signals: Iterable[str] | None = None) -> list[str]:
        """CSV column names: ``block.port`` for width 1, ``block.port[i]`` (1-based) else."""
        names = []
        for s in self.signals if signals is None else signals:
            w = self.width(s)
            names += [s] if w == 1 else [f"{s}[{i}]" for i in range(1, w + 1)]
        return names

    def to_csv(self, path: str | Path, signals: Sequence[str] | None = None) -> Path:
        """Write ``time`` and the signals (all by default) to a CSV file; return its path.

        Values are written with 17 significant digits, so reading the file back gives the
        same floats.
        """
        chosen = self.signals if signals is None else list(signals)
        blocks = [self.time[:, None]]
        for s in chosen:
            lo, hi = self._lookup(s)
            blocks.append(self._data[:, lo:hi])
        table = np.hstack(blocks)
        path = Path(path)
        with path.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(["time", *self.column_names(chosen)])
            for row in table:
                writer.writerow([repr(float(v)) for v in row])
        return path

    def plot(self, signals: Sequence[str] | None = None, *, title: str | None = None) -> Any:
        """Plot the signals against time, one panel per signal; return the figure.

        Vector signals get one line per element, labelled ``[1]``, ``[2]``, ... .
        """
        import matplotlib.pyplot as plt

        chosen = self.signals if signals is None else list(signals)
        if not chosen:
            raise ValueError("nothing to plot: the result has no signals")
        fig, axes = plt.subplots(len(chosen), 1, sharex=True, squeeze=False)
        fig.set_size_inches(8.0, 1.0 + 1.8 * len(chosen))
        for ax, name in zip(axes[:, 0], chosen, strict=True):
            values = self[name]
            if values.ndim == 1:
                ax.plot(self.time, values, drawstyle="steps-post")
            else:
                for i in range(values.shape[1]):
                    ax.plot(self.time, values[:, i], drawstyle="steps-post", label=f"[{i + 1}]")
                ax.legend(loc="best", fontsize="small", ncol=min(4, values.shape[1]))
            ax.set_ylabel(f"{name}\n[{self.units.get(name, '1')}]")
            ax.grid(True, alpha=0.3)
        axes[-1, 0].set_xlabel("time [s]")
        if title:
            fig.suptitle(title)
        fig.tight_layout()
        return fig

    def __repr__(self) -> str:
        state = "" if self.complete else ", partial"
        return (
            f"SimulationResult({len(self.time)} samples, h = {self.step:g} s, "
            f"{len(self._columns)} signals{state})"
        )


# ---------------------------------------------------------------------------------------
# compiled schedule
# ---------------------------------------------------------------------------------------


@dataclass(eq=False)
class _Entry:
    """One block as the run loop sees it (precomputed slices into the signal row)."""

    name: str
    block: Block
    feedthrough: bool
    every: int  # call on steps k with k % every == 0
    period: float  # h for continuous blocks, T for sampled ones
    lo: int
    hi: int
    outs: list[tuple[str, int, int]]
    ins: list[tuple[str, int, int]]
    sources: dict[str, str]  # input port -> "block.port" driving it
    outputs: Any  # bound block.outputs
    step: Any  # bound block.step
    steps: bool  # False when the block keeps Block's no-op step (not called)
    watches: tuple[WatchCheck, ...] = ()  # divergence checks after each step


@dataclass
class _Plan:
    entries: list[_Entry]
    n_signals: int
    columns: dict[str, tuple[int, int]]
    units: dict[str, str]
    consumed: np.ndarray  # column indices feeding some input


class Diagram:
    """A block diagram run by a fixed-step co-simulation master.

    Parameters
    ----------
    step : float
        Communication step h (s), > 0. Default 1 ms.
    t0 : float
        Start time (s). Sample k is at ``t0 + k*step``.

    See the module docstring for the semantics.
    """

    def __init__(self, step: float = 1e-3, t0: float = 0.0) -> None:
        if not _is_number(step) or not math.isfinite(step) or step <= 0:
            raise ValueError(f"step must be a finite number > 0 (s), got {step!r}")
        if not _is_number(t0) or not math.isfinite(t0):
            raise ValueError(f"t0 must be a finite number (s), got {t0!r}")
        self.step = float(step)
        self.t0 = float(t0)
        self._blocks: dict[str, Block] = {}
        self._connections: list[Connection] = []
        self._watches: dict[str, list[WatchCheck]] = {}

    # -- building ------------------------------------------------------------------------

    @property
    def blocks(self) -> Mapping[str, Block]:
        """The blocks by name, in the order they were added (a new dict each time)."""
        return dict(self._blocks)

    @property
    def connections(self) -> tuple[Connection, ...]:
        """The connections, in the order they were made."""
        return tuple(self._connections)

    def add(self, name: str, block: Block) -> Block:
        """Add ``block`` under ``name`` (letters, digits, ``_``, ``-``; no dots); return it."""
        if not isinstance(name, str) or not _BLOCK_NAME.match(name):
            raise ValueError(
                f"block name {name!r} is not valid: use letters, digits, '_' and '-', "
                "starting with a letter or '_' (no dots: 'block.port' names a port)"
            )
        if name in self._blocks:
            raise ValueError(f"the diagram already has a block named {name!r}")
        if not isinstance(block, Block):
            raise TypeError(
                f"block {name!r} must be an instance of nnpid_cosim.blocks.Block, "
                f"got {type(block).__name__}"
            )
        for other, existing in self._blocks.items():
            if existing is block:
                raise ValueError(
                    f"this {type(block).__name__} instance is already in the diagram as "
                    f"{other!r}; a block holds state, create a second instance"
                )
        self._blocks[name] = block
        return block

    def connect(self, source: str, *destinations: str) -> None:
        """Wire the output ``"block.port"`` ``source`` to one or more inputs ``"block.port"``.

        Names are checked by :meth:`check` (run calls it), so blocks may be added later.
        """
        if not destinations:
            raise ValueError(f"connect({source!r}) needs at least one destination 'block.port'")
        sb, sp = _split_endpoint(source, "the source")
        for dst in destinations:
            db, dp = _split_endpoint(dst, "the destination")
            self._connections.append(Connection(sb, sp, db, dp))

    def watch(self, name: str, check: WatchCheck) -> None:
        """Check block ``name`` after each of its steps with ``check(block) -> str | None``.

        A check returns None while the block is sound and a message otherwise (for example
        "weights diverged: max |w| = 3e12"); the run then stops with
        :class:`DivergenceError` naming the block, the message and the time, with the partial
        result. The block's name is checked by :meth:`check`.
        """
        if not callable(check):
            raise TypeError(f"watch({name!r}, ...) needs a callable check, got {check!r}")
        self._watches.setdefault(name, []).append(check)

    # -- checking ------------------------------------------------------------------------

    def check(self, t_end: float | None = None) -> None:
        """Raise :class:`DiagramError` listing every problem of the diagram (None if sound).

        With ``t_end`` also check that ``t_end - t0`` is a positive whole number of steps.
        """
        self._compile(t_end)

    def order(self) -> list[str]:
        """Block names in execution order (topological on direct-feedthrough edges)."""
        return [e.name for e in self._compile(None).entries]

    @staticmethod
    def _ports(block: Block, kind: str) -> Mapping[str, Port]:
        ports = getattr(block, kind, None)
        return ports if isinstance(ports, Mapping) else {}

    def _compile(self, t_end: float | None) -> _Plan:
        problems: list[str] = []
        h = self.step
        if not self._blocks:
            raise DiagramError(["the diagram has no blocks; add some with Diagram.add()"])
        if t_end is not None:
            problems += self._check_end(t_end)

        # ports and sample periods of each block
        every: dict[str, int] = {}
        for name, block in self._blocks.items():
            for kind in ("input_ports", "output_ports"):
                ports = getattr(block, kind, None)
                if not isinstance(ports, Mapping) or not all(
                    isinstance(k, str) and isinstance(p, Port) for k, p in ports.items()
                ):
                    problems.append(
                        f"block {name!r} ({type(block).__name__}): {kind} must map port names "
                        f"to Port records, got {ports!r}"
                    )
            T = block.sample_period
            if T is None:
                every[name] = 1
                continue
            m = round(T / h) if _is_number(T) and math.isfinite(T) else 0
            if not (_is_number(T) and math.isfinite(T) and T > 0):
                problems.append(
                    f"block {name!r} ({type(block).__name__}): sample_period must be a number "
                    f"> 0 (s) or None, got {T!r}"
                )
            elif m < 1 or abs(T / h - m) > _MULTIPLE_RTOL * max(1, m):
                lower = max(1, math.floor(T / h)) * h
                problems.append(
                    f"block {name!r} ({type(block).__name__}): sample_period {T:g} s is not an "
                    f"integer multiple of the step {h:g} s (nearest: {lower:g} s or "
                    f"{lower + h:g} s)"
                )
            else:
                every[name] = m

        # connections
        driver: dict[tuple[str, str], Connection] = {}
        names = ", ".join(self._blocks)
        for c in self._connections:
            ok = True
            for bname, pname, kind, role in (
                (c.src_block, c.src_port, "output_ports", "output"),
                (c.dst_block, c.dst_port, "input_ports", "input"),
            ):
                if bname not in self._blocks:
                    problems.append(f"connection '{c}': no block named {bname!r} (blocks: {names})")
                    ok = False
                    continue
                block = self._blocks[bname]
                ports = self._ports(block, kind)
                if pname not in ports:
                    listed = ", ".join(ports) or "none"
                    hint = self._port_hint(block, role, pname)
                    problems.append(
                        f"connection '{c}': block {bname!r} ({type(block).__name__}) has no "
                        f"{role} port {pname!r} ({role} ports: {listed})" + hint
                    )
                    ok = False
            key = (c.dst_block, c.dst_port)
            if key in driver:
                problems.append(
                    f"input '{c.destination}' is driven twice: by '{driver[key].source}' and "
                    f"by '{c.source}'"
                )
                continue
            driver[key] = c
            if not ok:
                continue
            w_src = self._ports(self._blocks[c.src_block], "output_ports")[c.src_port].width
            w_dst = self._ports(self._blocks[c.dst_block], "input_ports")[c.dst_port].width
            if w_src != w_dst:
                problems.append(
                    f"connection '{c}': width mismatch, output '{c.source}' has width {w_src} "
                    f"but input '{c.destination}' has width {w_dst}"
                )
            u_src = self._ports(self._blocks[c.src_block], "output_ports")[c.src_port].unit
            u_dst = self._ports(self._blocks[c.dst_block], "input_ports")[c.dst_port].unit
            if _units_clash(u_src, u_dst):
                problems.append(
                    f"connection '{c}': unit mismatch, output '{c.source}' is in {u_src} but "
                    f"input '{c.destination}' expects {u_dst} (convert with a Gain whose "
                    "input_unit and output_unit say so)"
                )

        for name in self._watches:
            if name not in self._blocks:
                problems.append(f"watch: no block named {name!r} (blocks: {names})")

        for name, block in self._blocks.items():
            for pname in self._ports(block, "input_ports"):
                if (name, pname) not in driver:
                    problems.append(
                        f"block {name!r} ({type(block).__name__}): input port {pname!r} is not "
                        "connected"
                    )

        if problems:
            raise DiagramError(problems)

        order = self._topological_order(driver)
        return self._layout(order, driver, every)

    @staticmethod
    def _port_hint(block: Block, role: str, port: str) -> str:
        """``"; " + block.port_hint(role, port)`` when the block offers one, else ``""``."""
        hint = getattr(block, "port_hint", None)
        if not callable(hint):
            return ""
        try:
            text = hint(role, port)
        except Exception:  # noqa: BLE001 - a hint must never hide the problem itself
            return ""
        return f"; {text}" if text else ""

    def _check_end(self, t_end: float) -> list[str]:
        if not _is_number(t_end) or not math.isfinite(t_end):
            return [f"t_end must be a finite number (s), got {t_end!r}"]
        span = (t_end - self.t0) / self.step
        n = round(span)
        if n < 1:
            return [
                f"t_end = {t_end:g} s must be at least one step ({self.step:g} s) after "
                f"t0 = {self.t0:g} s"
            ]
        if abs(span - n) > _MULTIPLE_RTOL * max(1, n):
            return [
                f"t_end = {t_end:g} s is not t0 + a whole number of steps of {self.step:g} s "
                f"(nearest: {self.t0 + math.floor(span) * self.step:.9g} s or "
                f"{self.t0 + math.ceil(span) * self.step:.9g} s)"
            ]
        return []

    def _topological_order(self, driver: Mapping[tuple[str, str], Connection]) -> list[str]:
        """Kahn's algorithm on feedthrough edges (src -> dst where dst has feedthrough)."""
        preds: dict[str, set[str]] = {name: set() for name in self._blocks}
        for (dst, _), c in driver.items():
            if self._blocks[dst].direct_feedthrough:
                preds[dst].add(c.src_block)
        order: list[str] = []
        placed: set[str] = set()
        remaining = list(self._blocks)  # insertion order breaks ties
        while remaining:
            for name in remaining:
                if preds[name] <= placed:
                    order.append(name)
                    placed.add(name)
                    remaining.remove(name)
                    break
            else:
                cycle = self._find_cycle({n: preds[n] - placed for n in remaining})
                loop = " -> ".join(repr(n) for n in [*cycle, cycle[0]])
                raise DiagramError(
                    [
                        f"algebraic loop through blocks {loop}: every block on it has direct "
                        "feedthrough, so none of their outputs can be computed first; break "
                        "the loop with a block without direct feedthrough (a plant, a "
                        "UnitDelay) or give one block a state"
                    ]
                )
        return order

    @staticmethod
    def _find_cycle(preds: Mapping[str, set[str]]) -> list[str]:
        """Return one cycle (in signal-flow order) of the graph given by ``preds``."""
        start = next(iter(preds))
        path: list[str] = [start]
        seen = {start: 0}
        node = start
        while True:
            node = sorted(preds[node], key=list(preds).index)[0]
            if node in seen:
                cycle = path[seen[node] :][::-1]  # the walk went against the signal flow
                first = min(range(len(cycle)), key=lambda i: list(preds).index(cycle[i]))
                return cycle[first:] + cycle[:first]  # start at the first block added
            seen[node] = len(path)
            path.append(node)

    def _layout(
        self, order: list[str], driver: Mapping[tuple[str, str], Connection], every: dict
    ) -> _Plan:
        columns: dict[str, tuple[int, int]] = {}
        units: dict[str, str] = {}
        pos = 0
        spans: dict[str, tuple[int, int]] = {}
        for name in order:
            start = pos
            for pname, port in self._ports(self._blocks[name], "output_ports").items():
                columns[f"{name}.{pname}"] = (pos, pos + port.width)
                units[f"{name}.{pname}"] = port.unit
                pos += port.width
            spans[name] = (start, pos)
        consumed: set[int] = set()
        entries = []
        for name in order:
            block = self._blocks[name]
            outs = [(p, *columns[f"{name}.{p}"]) for p in self._ports(block, "output_ports")]
            ins, sources = [], {}
            for p in self._ports(block, "input_ports"):
                c = driver[(name, p)]
                lo, hi = columns[c.source]
                ins.append((p, lo, hi))
                sources[p] = c.source
                consumed.update(range(lo, hi))
            m = every[name]
            entries.append(
                _Entry(
                    name=name,
                    block=block,
                    feedthrough=bool(block.direct_feedthrough),
                    every=m,
                    period=self.step if block.sample_period is None else float(block.sample_period),
                    lo=spans[name][0],
                    hi=spans[name][1],
                    outs=outs,
                    ins=ins,
                    sources=sources,
                    outputs=block.outputs,
                    step=block.step,
                    steps=type(block).step is not Block.step or bool(self._watches.get(name)),
                    watches=tuple(self._watches.get(name, ())),
                )
            )
        return _Plan(entries, pos, columns, units, np.array(sorted(consumed), dtype=int))

    def __repr__(self) -> str:
        return (
            f"Diagram(step={self.step:g}, t0={self.t0:g}; {len(self._blocks)} blocks, "
            f"{len(self._connections)} connections)"
        )

    # -- running -------------------------------------------------------------------------

    def run(self, t_end: float, *, record: Sequence[str] | None = None) -> SimulationResult:
        """Check the diagram, then simulate from ``t0`` to ``t_end`` (s).

        Parameters
        ----------
        t_end : float
            End time (s); ``t_end - t0`` must be a whole number of steps.
        record : sequence of str, optional
            ``"block.port"`` names to keep in the result (default: every output port).
            All signals are held in memory during the run (8 bytes per element per sample).

        Returns
        -------
        SimulationResult

        Raises
        ------
        DiagramError
            The diagram is inconsistent (nothing was run).
        NonFiniteSignalError, SimulationError
            A block failed or received NaN/Inf; ``.result`` holds the partial result.
        """
        plan = self._compile(t_end)
        if record is not None:
            unknown = [r for r in record if r not in plan.columns]
            if unknown:
                raise DiagramError(
                    [
                        f"record: no output port {r!r}; output ports: " + ", ".join(plan.columns)
                        for r in unknown
                    ]
                )
        n = round((float(t_end) - self.t0) / self.step)
        return _Run(plan, self.t0, self.step, n, record).execute()


class _Run:
    """One execution of a compiled plan (the run loop and its error handling)."""

    def __init__(
        self, plan: _Plan, t0: float, h: float, n: int, record: Sequence[str] | None
    ) -> None:
        self.plan = plan
        self.t0 = t0
        self.h = h
        self.n = n
        self.record = record
        self.data = np.full((n + 1, plan.n_signals), np.nan)
        self.rows_done = 0  # rows 0..rows_done-1 are complete

    def result(self, complete: bool, wall: float) -> SimulationResult:
        k = self.rows_done
        time = self.t0 + np.arange(k) * self.h
        plan = self.plan
        names = list(plan.columns) if self.record is None else list(self.record)
        if names == list(plan.columns):
            data, columns = self.data[:k], dict(plan.columns)
        else:
            idx, columns, pos = [], {}, 0
            for s in names:
                lo, hi = plan.columns[s]
                idx += range(lo, hi)
                columns[s] = (pos, pos + hi - lo)
                pos += hi - lo
            data = self.data[:k, idx]
        units = {s: plan.units[s] for s in columns}
        return SimulationResult(
            time, data, columns, units, step=self.h, complete=complete, wall_time=wall
        )

    def execute(self) -> SimulationResult:
        start = _time.perf_counter()
        initialized: list[_Entry] = []
        failure: BaseException | None = None
        try:
            for e in self.plan.entries:
                initialized.append(e)
                try:
                    e.block.initialize(self.t0)
                except Exception as exc:
                    raise self._wrap(exc, e, "initialize", self.t0) from exc
            self._loop()
        except BaseException as exc:
            failure = exc
            raise
        finally:
            self._terminate(initialized, failure, _time.perf_counter() - start)
        return self.result(True, _time.perf_counter() - start)

    def _terminate(self, entries: list[_Entry], failure: BaseException | None, wall: float):
        if isinstance(failure, SimulationError) and failure.result is None:
            failure.result = self.result(False, wall)
        errors: list[SimulationError] = []
        t_last = self.t0 + max(self.rows_done - 1, 0) * self.h
        for e in entries:
            try:
                e.block.terminate()
            except Exception as exc:  # noqa: BLE001 - every block must get its terminate()
                errors.append(self._wrap(exc, e, "terminate", t_last))
        if not errors:
            return
        if failure is None:
            raise errors[0] from errors[0].__cause__
        if hasattr(failure, "add_note"):  # Python >= 3.11
            for err in errors:
                failure.add_note(f"while cleaning up: {err}")

    def _wrap(
        self, exc: Exception, e: _Entry, phase: str, t: float, port: str | None = None
    ) -> SimulationError:
        if isinstance(exc, SimulationError):
            return exc
        return SimulationError(
            f"block {e.name!r} ({type(e.block).__name__}) failed in {phase}() at "
            f"{_time_str(t)}: {type(exc).__name__}: {exc}",
            block=e.name,
            time=t,
            phase=phase,
            port=port,
        )

    def _validate_outputs(self, e: _Entry, out: Any, t: float) -> None:
        if not isinstance(out, Mapping):
            raise SimulationError(
                f"block {e.name!r} ({type(e.block).__name__}): outputs() must return a dict "
                f"{{port: array}}, got {type(out).__name__} at {_time_str(t)}",
                block=e.name,
                time=t,
                phase="outputs",
            )
        expected = [p for p, _, _ in e.outs]
        missing = [p for p in expected if p not in out]
        extra = [p for p in out if p not in expected]
        if missing or extra:
            raise SimulationError(
                f"block {e.name!r} ({type(e.block).__name__}): outputs() returned ports "
                f"{sorted(out)}, expected {expected} at {_time_str(t)}",
                block=e.name,
                time=t,
                phase="outputs",
            )
        for p, lo, hi in e.outs:
            shape = np.shape(out[p])
            if shape != (hi - lo,) and not (hi - lo == 1 and shape == ()):
                raise SimulationError(
                    f"block {e.name!r} ({type(e.block).__name__}): output port {p!r} has width "
                    f"{hi - lo} but outputs() returned shape {shape} at {_time_str(t)}",
                    block=e.name,
                    time=t,
                    phase="outputs",
                    port=p,
                )

    def _find_non_finite(self, k: int, only: _Entry | None = None) -> None:
        """Raise for the first input (in execution order) that consumes a NaN/Inf at step k."""
        row = self.data[k]
        t = self.t0 + k * self.h
        for e in self.plan.entries if only is None else [only]:
            if e.every != 1 and k % e.every:
                continue  # not on its tick: the block does not read its inputs now
            for p, lo, hi in e.ins:
                value = row[lo:hi]
                if not np.all(np.isfinite(value)):
                    self.rows_done = k + 1
                    raise NonFiniteSignalError(
                        f"non-finite value {value.tolist()} at input '{e.name}.{p}' "
                        f"({type(e.block).__name__}) at {_time_str(t)}, coming from "
                        f"'{e.sources[p]}'; the run was stopped (partial result in .result)",
                        block=e.name,
                        port=p,
                        time=t,
                        phase="outputs" if e.feedthrough else "step",
                        source=e.sources[p],
                        value=value.copy(),
                    )

    def _run_watches(self, e: _Entry, t: float) -> None:
        """Raise :class:`DivergenceError` if a check of ``e`` reports a problem at ``t``."""
        for check in e.watches:
            message = check(e.block)
            if message:
                raise DivergenceError(
                    f"block {e.name!r} ({type(e.block).__name__}) diverged at {_time_str(t)}: "
                    f"{message}; the run was stopped (partial result in .result)",
                    block=e.name,
                    time=t,
                    phase="step",
                    check=str(message),
                )

    def _loop(self) -> None:  # noqa: C901 - the hot loop is kept in one place on purpose
        plan, data, t0, h, n = self.plan, self.data, self.t0, self.h, self.n
        ro = data.view()
        ro.flags.writeable = False  # inputs are read-only views into the record
        entries = plan.entries
        check_all = len(plan.consumed) == plan.n_signals
        consumed = plan.consumed
        ones = np.ones(plan.n_signals if check_all else len(consumed))
        isfinite = math.isfinite
        e = entries[0]
        phase = "outputs"
        t = t0
        for k in range(n + 1):
            t = t0 + k * h
            row = data[k]
            rorow = ro[k]
            stepping = []
            phase = "outputs"
            try:
                for e in entries:
                    every = e.every
                    if every != 1 and k % every:
                        row[e.lo : e.hi] = data[k - 1, e.lo : e.hi]  # zero-order hold
                        continue
                    ins = {p: rorow[lo:hi] for p, lo, hi in e.ins} if e.feedthrough else None
                    out = e.outputs(t, ins)
                    if k == 0:
                        self._validate_outputs(e, out, t)
                    for p, lo, hi in e.outs:
                        row[lo:hi] = out[p]
                    if e.steps:
                        stepping.append((e, ins))
                probe = rorow if check_all else rorow[consumed]
                if not isfinite(probe.dot(ones)):  # a BLAS sum: NaN and Inf propagate
                    self._find_non_finite(k)
                self.rows_done = k + 1
                if k == n:
                    break
                phase = "step"
                for e, ins in stepping:
                    if ins is None:
                        ins = {p: rorow[lo:hi] for p, lo, hi in e.ins}
                    e.step(t, e.period, ins)
                    if e.watches:
                        self._run_watches(e, t + e.period)
            except SimulationError:
                raise
            except Exception as exc:
                if phase == "outputs" and e.feedthrough:
                    # a block that chokes on NaN: report the NaN, not the symptom
                    self._find_non_finite(k, only=e)
                raise self._wrap(exc, e, phase, t) from exc
