"""Subsystems: a diagram inside a block, flattened when the outer diagram is checked.

A :class:`Subsystem` is a block whose input and output ports map onto ports of the blocks of
an inner :class:`~nnpid_cosim.diagram.Diagram` (Simulink's Subsystem with its Inport and
Outport blocks). It nests. It never runs as a block: :func:`flatten` replaces it by its inner
blocks, renamed ``"sub.g"`` (``"outer.inner.g"`` when nested), and rewires the connections to
and from its ports onto the inner ports. Every check of the master (algebraic loops, units,
widths, sample periods, unconnected inputs) therefore sees through it, errors name the inner
blocks by their full names, the result holds ``"sub.g.y"``, and a diagram with subsystems
runs exactly as the same diagram written flat.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from ..blocks.base import Block, Port
from .compile import Connection, _split_endpoint
from .errors import WatchCheck

if TYPE_CHECKING:
    from .core import Diagram

__all__ = ["Subsystem", "flatten"]


class Subsystem(Block):
    """A block made of an inner diagram.

    Parameters
    ----------
    inner : Diagram
        The inner diagram. Its blocks, connections and watches are used; its step and t0
        are not (the outer master's step runs every block).
    inputs : mapping of str to str or sequence of str
        Subsystem input port -> the inner input(s) it drives, ``{"u": "g.u"}`` or
        ``{"u": ["g.u", "h.u"]}`` (an Inport fanning out).
    outputs : mapping of str to str
        Subsystem output port -> the inner output it shows, ``{"y": "g.y"}`` (an Outport).

    Ports
    -----
    in: one per entry of ``inputs``, width and unit of the (first) inner input; out: one
    per entry of ``outputs``, width and unit of the inner output.

    States: those of the inner blocks. Maths: the inner diagram's.
    """

    def __init__(
        self,
        inner: Diagram,
        inputs: Mapping[str, str | Sequence[str]] | None = None,
        outputs: Mapping[str, str] | None = None,
    ) -> None:
        from .core import Diagram

        if not isinstance(inner, Diagram):
            raise TypeError(f"Subsystem needs a Diagram, got {type(inner).__name__}")
        self.inner = inner
        #: subsystem input -> the inner (block, port) it drives
        self.input_map: dict[str, tuple[tuple[str, str], ...]] = {}
        #: subsystem output -> the inner (block, port) it shows
        self.output_map: dict[str, tuple[str, str]] = {}
        problems = []
        for port, targets in dict(inputs or {}).items():
            listed = [targets] if isinstance(targets, str) else list(targets)
            if not listed:
                problems.append(f"input {port!r} maps to no inner input")
            ends = tuple(_split_endpoint(t, f"Subsystem input {port!r}") for t in listed)
            for b, p in ends:
                problems += self._missing(b, p, "input_ports", f"input {port!r}")
            self.input_map[str(port)] = ends
        for port, target in dict(outputs or {}).items():
            b, p = _split_endpoint(target, f"Subsystem output {port!r}")
            problems += self._missing(b, p, "output_ports", f"output {port!r}")
            self.output_map[str(port)] = (b, p)
        if problems:
            raise ValueError("Subsystem: " + "; ".join(problems))

    def _missing(self, block: str, port: str, kind: str, what: str) -> list[str]:
        blocks = self.inner.blocks
        if block not in blocks:
            return [f"{what} maps to '{block}.{port}' but the inner diagram has no block "
                    f"{block!r} (blocks: {', '.join(blocks) or 'none'})"]  # fmt: skip
        ports = blocks[block].input_ports if kind == "input_ports" else blocks[block].output_ports
        if port not in ports:
            role = kind.split("_")[0]
            return [f"{what} maps to '{block}.{port}' but {block!r} has no {role} port "
                    f"{port!r} ({role} ports: {', '.join(ports) or 'none'})"]  # fmt: skip
        return []

    @property
    def input_ports(self) -> dict[str, Port]:  # type: ignore[override]
        blocks = self.inner.blocks
        return {k: blocks[v[0][0]].input_ports[v[0][1]] for k, v in self.input_map.items()}

    @property
    def output_ports(self) -> dict[str, Port]:  # type: ignore[override]
        blocks = self.inner.blocks
        return {k: blocks[b].output_ports[p] for k, (b, p) in self.output_map.items()}

    @property
    def log_ports(self) -> dict[str, Port]:  # type: ignore[override]
        return {}

    def flat_inputs(self, port: str) -> list[tuple[str, str]]:
        """The inner inputs (full dotted names relative to this subsystem) ``port`` drives."""
        ends = []
        for b, p in self.input_map[port]:
            block = self.inner.blocks[b]
            if isinstance(block, Subsystem):
                ends += [(f"{b}.{ib}", ip) for ib, ip in block.flat_inputs(p)]
            else:
                ends.append((b, p))
        return ends

    def flat_output(self, port: str) -> tuple[str, str]:
        """The inner output (full dotted name relative to this subsystem) behind ``port``."""
        b, p = self.output_map[port]
        block = self.inner.blocks[b]
        if isinstance(block, Subsystem):
            ib, ip = block.flat_output(p)
            return f"{b}.{ib}", ip
        return b, p

    def outputs(self, t, inputs):  # type: ignore[override]  # pragma: no cover
        raise RuntimeError("a Subsystem is flattened by the diagram check and never run")

    def __repr__(self) -> str:
        return (
            f"Subsystem({len(self.inner.blocks)} blocks; in: {', '.join(self.input_map) or '-'}; "
            f"out: {', '.join(self.output_map) or '-'})"
        )


def outport_aliases(blocks: Mapping[str, Block], prefix: str = "") -> dict[str, str]:
    """``{"ctl.u": "ctl.nnpid.u"}``: every subsystem output port (nested too) by its outer
    name, mapped to the flat inner output it shows."""
    aliases: dict[str, str] = {}
    for name, block in blocks.items():
        if isinstance(block, Subsystem):
            for port in block.output_map:
                ib, ip = block.flat_output(port)
                aliases[f"{prefix}{name}.{port}"] = f"{prefix}{name}.{ib}.{ip}"
            aliases.update(outport_aliases(block.inner.blocks, f"{prefix}{name}."))
    return aliases


def flatten(
    blocks: Mapping[str, Block],
    connections: Sequence[Connection],
    watches: Mapping[str, Sequence[WatchCheck]],
) -> tuple[dict[str, Block], list[Connection], dict[str, list[WatchCheck]], list[str]]:
    """Replace every :class:`Subsystem` by its inner blocks (names ``"sub.g"``).

    Returns the flat blocks, connections and watches and a list of problems (a connection
    to a subsystem port that does not exist, one block instance in two places).
    """
    flat: dict[str, Block] = {}
    wires: list[Connection] = []
    checks: dict[str, list[WatchCheck]] = {}
    problems: list[str] = []
    subs = {n: b for n, b in blocks.items() if isinstance(b, Subsystem)}
    for name, block in blocks.items():
        if name in subs:
            ib, ic, iw, ip = flatten(
                block.inner.blocks, block.inner.connections, block.inner._watches
            )
            problems += [f"subsystem {name!r}: {p}" for p in ip]
            flat.update({f"{name}.{k}": v for k, v in ib.items()})
            wires += [
                Connection(
                    f"{name}.{c.src_block}",
                    c.src_port,
                    f"{name}.{c.dst_block}",
                    c.dst_port,
                    c.element,
                )  # fmt: skip
                for c in ic
            ]
            checks.update({f"{name}.{k}": list(v) for k, v in iw.items()})
        else:
            flat[name] = block
    for name, w in watches.items():
        checks.setdefault(name, []).extend(w)
    for c in connections:
        src_block, src_port = c.src_block, c.src_port
        if src_block in subs:
            sub = subs[src_block]
            if src_port not in sub.output_map:
                problems.append(
                    f"connection '{c}': subsystem {src_block!r} has no output port {src_port!r} "
                    f"(output ports: {', '.join(sub.output_map) or 'none'})"
                )
                continue
            ib, src_port = sub.flat_output(src_port)
            src_block = f"{c.src_block}.{ib}"
        if c.dst_block in subs:
            sub = subs[c.dst_block]
            if c.dst_port not in sub.input_map:
                problems.append(
                    f"connection '{c}': subsystem {c.dst_block!r} has no input port "
                    f"{c.dst_port!r} (input ports: {', '.join(sub.input_map) or 'none'})"
                )
                continue
            for ib, ip in sub.flat_inputs(c.dst_port):
                wires.append(Connection(src_block, src_port, f"{c.dst_block}.{ib}", ip, c.element))
        else:
            wires.append(Connection(src_block, src_port, c.dst_block, c.dst_port, c.element))
    seen: dict[int, str] = {}
    for name, block in flat.items():
        other = seen.setdefault(id(block), name)
        if other != name:
            problems.append(
                f"blocks {other!r} and {name!r} are one {type(block).__name__} instance (the same "
                "inner diagram in two subsystems?); a block holds state, give each its own"
            )
    return flat, wires, checks, problems
