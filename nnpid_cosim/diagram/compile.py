"""Checking a diagram and compiling it into the schedule the run loop executes.

:func:`compile_plan` refuses an inconsistent diagram with a :class:`DiagramError` listing
every problem (unknown block or port, unconnected input, input driven twice, mismatched
widths or units, sample period not a multiple of the step, t_end not a whole number of
steps, algebraic loop); for a sound one it returns the execution order (topological on the
direct-feedthrough edges) with each block's slice of the signal row precomputed.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..blocks.base import Block, Port
from ..blocks.log_signals import log_interface
from .errors import DiagramError, WatchCheck
from .units import infer_units, unit_problem

__all__ = ["Connection", "compile_plan"]

#: Relative tolerance for "T is an integer multiple of h" and "t_end - t0 is N steps".
_MULTIPLE_RTOL = 1e-9


@dataclass(frozen=True)
class Connection:
    """A wire from the output port ``src_block.src_port`` to the input ``dst_block.dst_port``."""

    src_block: str
    src_port: str
    dst_block: str
    dst_port: str
    #: The 1-based element of the output that drives the input (``"arm.q[2] -> x.u"``), or
    #: None for the whole port.
    element: int | None = None

    @property
    def source(self) -> str:
        """``"block.port"`` of the driving output (``"block.port[i]"`` for one element)."""
        index = "" if self.element is None else f"[{self.element}]"
        return f"{self.src_block}.{self.src_port}{index}"

    @property
    def source_port(self) -> str:
        """``"block.port"`` of the driving output port (without the element)."""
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
    # outputs the same at every sample (a Constant): read at t0 only, held in the record
    held: bool = False


@dataclass
class _Plan:
    entries: list[_Entry]
    n_signals: int
    columns: dict[str, tuple[int, int]]
    units: dict[str, str]
    consumed: np.ndarray  # column indices feeding some input
    # "block.signal" -> (entry, signal, Port) of every logged signal a run may record
    log_ports: dict[str, tuple[_Entry, str, Port]] = field(default_factory=dict)
    # block name -> its log function t -> {signal: value}
    log_fns: dict[str, Callable[[float], Mapping[str, Any]]] = field(default_factory=dict)


class _Compiler:
    """The checks and the layout over one diagram's blocks, connections and watches."""

    def __init__(
        self,
        blocks: Mapping[str, Block],
        connections: Sequence[Connection],
        watches: Mapping[str, Sequence[WatchCheck]],
        step: float,
        t0: float,
    ) -> None:
        self._blocks = dict(blocks)
        self._connections = list(connections)
        self._watches = dict(watches)
        self.step = step
        self.t0 = t0

    @staticmethod
    def _ports(block: Block, kind: str) -> Mapping[str, Port]:
        ports = block.input_ports if kind == "input_ports" else block.output_ports
        return ports if isinstance(ports, Mapping) else {}

    def compile(self, t_end: float | None, problems: Sequence[str] = ()) -> _Plan:
        problems = list(problems)
        h = self.step
        if not self._blocks:
            raise DiagramError(["the diagram has no blocks; add some with Diagram.add()"])
        if t_end is not None:
            problems += self._check_end(t_end)

        # ports and sample periods of each block
        every: dict[str, int] = {}
        for name, block in self._blocks.items():
            for kind, ports in (("input_ports", block.input_ports),
                                ("output_ports", block.output_ports)):  # fmt: skip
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

        self._infer_widths()

        # connections
        driver: dict[tuple[str, str], Connection] = {}
        wired: list[Connection] = []  # connections between existing ports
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
                    logged = log_interface(block)
                    if role == "output" and logged and pname in logged[0]:
                        hint += (
                            f"; {pname!r} is a logged signal: record it with "
                            f"record=['{bname}.{pname}'], it cannot be wired"
                        )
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
            if c.element is not None:
                if not 1 <= c.element <= w_src:
                    problems.append(
                        f"connection '{c}': output '{c.source_port}' has elements 1..{w_src} "
                        f"(1-based), not {c.element}"
                    )
                    continue
                w_src = 1
            w_dst = self._ports(self._blocks[c.dst_block], "input_ports")[c.dst_port].width
            if w_src != w_dst:
                problems.append(
                    f"connection '{c}': width mismatch, output '{c.source}' has width {w_src} "
                    f"but input '{c.destination}' has width {w_dst}"
                )
            wired.append(c)

        self._units = self._infer_units(wired, problems)
        for c in wired:
            u_dst = self._ports(self._blocks[c.dst_block], "input_ports")[c.dst_port].unit
            u_src = self._units[(c.src_block, c.src_port)]
            first = self._unit_origin.get((c.src_block, c.src_port))
            message = unit_problem(
                str(c), c.source, u_src, c.destination, u_dst, first and ".".join(first)
            )
            if message:
                problems.append(message)

        for name in self._watches:
            if name not in self._blocks:
                problems.append(f"watch: no block named {name!r} (blocks: {names})")

        for name, block in self._blocks.items():
            optional = block.optional_inputs
            for pname in self._ports(block, "input_ports"):
                if (name, pname) not in driver and pname not in optional:
                    unwired = block.unconnected_hint
                    problems.append(
                        f"block {name!r} ({type(block).__name__}): input port {pname!r} is not "
                        "connected" + (f"; {unwired}" if unwired else "")
                    )

        if problems:
            raise DiagramError(problems)

        declared, demotable = self._feedthrough_sets(driver)
        self._feedthrough = declared
        try:
            order = self._topological_order(driver)
        except DiagramError:
            if not demotable:
                raise
            # a loop closed only through outputs that do not depend on the inputs: run the
            # blocks that close it as without feedthrough (their feedthrough outputs are
            # not wired, so nothing reads them within the sample)
            self._feedthrough = {n: v and n not in demotable for n, v in declared.items()}
            order = self._topological_order(driver)
        return self._layout(order, driver, every)

    def _infer_widths(self) -> None:
        """Let blocks that infer their width (a scalar Gain) take it from their drivers.

        A block overrides :meth:`~nnpid_cosim.blocks.base.Block.infer_widths` (``{input port:
        width of its driver} -> bool``, True when it changed its ports); repeated until
        nothing changes, so a chain of such blocks resolves in any insertion order.
        """
        hooks = {n: b.infer_widths for n, b in self._blocks.items()
                 if type(b).infer_widths is not Block.infer_widths}  # fmt: skip
        if not hooks:
            return
        for _ in range(len(self._blocks) + 1):
            changed = False
            for name, hook in hooks.items():
                widths = {}
                for c in self._connections:
                    if c.dst_block != name or c.src_block not in self._blocks:
                        continue
                    port = self._ports(self._blocks[c.src_block], "output_ports").get(c.src_port)
                    if port is not None:
                        widths[c.dst_port] = port.width if c.element is None else 1
                changed |= bool(hook(widths))
            if not changed:
                return

    def _infer_units(
        self, wired: Sequence[Connection], problems: list[str]
    ) -> dict[tuple[str, str], str]:
        """Effective unit of every output port (see :mod:`.units`)."""
        declared_out, declared_in = {}, {}
        for name, block in self._blocks.items():
            for p, port in self._ports(block, "output_ports").items():
                declared_out[(name, p)] = port.unit
            for p, port in self._ports(block, "input_ports").items():
                declared_in[(name, p)] = port.unit
        drivers = {(c.dst_block, c.dst_port): (c.src_block, c.src_port) for c in wired}
        self._unit_origin: dict[tuple[str, str], tuple[str, str]] = {}
        return infer_units(
            list(self._blocks),
            declared_out,
            declared_in,
            drivers,
            problems.append,
            self._unit_origin,
        )

    @staticmethod
    def _port_hint(block: Block, role: str, port: str) -> str:
        """``"; " + block.port_hint(role, port)`` when the block gives one, else ``""``."""
        try:
            text = block.port_hint(role, port)
        except Exception:  # noqa: BLE001 - a hint must never hide the problem itself
            return ""
        return f"; {text}" if text else ""

    def _check_end(self, t_end: float) -> list[str]:
        if not _is_number(t_end) or not math.isfinite(t_end):
            return [f"t_end must be a finite number (s), got {t_end!r}"]
        span = (t_end - self.t0) / self.step
        if not math.isfinite(span):  # a step so small that the count overflows a float
            return [
                f"t_end - t0 = {t_end - self.t0:g} s is more steps of {self.step:g} s than a "
                "number can count; use a longer step"
            ]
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

    def _feedthrough_sets(
        self, driver: Mapping[tuple[str, str], Connection]
    ) -> tuple[dict[str, bool], set[str]]:
        """Each block's declared feedthrough, and the blocks that may run without it.

        A block that names its feedthrough outputs (``feedthrough_outputs``, e.g. an FMU
        whose ModelStructure says which outputs depend on inputs) and wires none of them to
        an input may run as a block without feedthrough: that is done only when its
        declared feedthrough would otherwise close an algebraic loop. Its unwired
        feedthrough outputs (recorded only) are then read before the block's inputs of the
        same sample are set.
        """
        wired: dict[str, set[str]] = {}
        for c in driver.values():
            wired.setdefault(c.src_block, set()).add(c.src_port)
        declared: dict[str, bool] = {}
        demotable: set[str] = set()
        for name, block in self._blocks.items():
            declared[name] = bool(block.direct_feedthrough)
            ports = block.feedthrough_outputs
            if declared[name] and ports is not None and not wired.get(name, set()) & set(ports):
                demotable.add(name)
        return declared, demotable

    def _topological_order(self, driver: Mapping[tuple[str, str], Connection]) -> list[str]:
        """Kahn's algorithm on feedthrough edges (src -> dst where dst has feedthrough)."""
        preds: dict[str, set[str]] = {name: set() for name in self._blocks}
        for (dst, _), c in driver.items():
            if self._feedthrough[dst]:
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
                units[f"{name}.{pname}"] = self._units.get((name, pname), port.unit or "1")
                pos += port.width
            spans[name] = (start, pos)
        consumed: set[int] = set()
        entries = []
        for name in order:
            block = self._blocks[name]
            outs = [(p, *columns[f"{name}.{p}"]) for p in self._ports(block, "output_ports")]
            ins, sources = [], {}
            for p in self._ports(block, "input_ports"):
                c = driver.get((name, p))
                if c is None:  # an optional input left unwired: the block feeds it itself
                    continue
                lo, hi = columns[c.source_port]
                if c.element is not None:
                    lo, hi = lo + c.element - 1, lo + c.element
                ins.append((p, lo, hi))
                sources[p] = c.source
                consumed.update(range(lo, hi))
            m = every[name]
            steps = type(block).step is not Block.step or bool(self._watches.get(name))
            entries.append(
                _Entry(
                    name=name,
                    block=block,
                    feedthrough=self._feedthrough[name],
                    every=m,
                    period=self.step if block.sample_period is None else float(block.sample_period),
                    lo=spans[name][0],
                    hi=spans[name][1],
                    outs=outs,
                    ins=ins,
                    sources=sources,
                    outputs=block.outputs,
                    step=block.step,
                    steps=steps,
                    watches=tuple(self._watches.get(name, ())),
                    held=block.constant_outputs is True and not ins and not steps,
                )
            )
        log_ports, log_fns = {}, {}
        for e in entries:
            interface = log_interface(e.block)
            if interface is None:
                continue
            ports, log_fns[e.name] = interface
            for s, port in ports.items():
                if isinstance(port, Port) and f"{e.name}.{s}" not in columns:
                    log_ports[f"{e.name}.{s}"] = (e, s, port)
        consumed_columns = np.array(sorted(consumed), dtype=int)
        return _Plan(entries, pos, columns, units, consumed_columns, log_ports, log_fns)


def compile_plan(
    blocks: Mapping[str, Block],
    connections: Sequence[Connection],
    watches: Mapping[str, Sequence[WatchCheck]],
    step: float,
    t0: float,
    t_end: float | None,
    problems: Sequence[str] = (),
) -> _Plan:
    """Check a diagram and return its schedule; raise :class:`DiagramError` listing every
    problem (``problems`` found before, by the flattening of subsystems, come first). With
    ``t_end`` also check that ``t_end - t0`` is a whole number of steps."""
    return _Compiler(blocks, connections, watches, step, t0).compile(t_end, problems)
