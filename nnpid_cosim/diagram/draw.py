"""A picture of a diagram: Graphviz's ``dot`` lays it out, as SVG, PNG or PDF.

Every block is a box with its name and type on top, its input ports on the left and its
output ports on the right (logged signals, which are recorded but not wired, listed
underneath); every wire goes from an output port to an input port and is labelled with its
width and unit (the unit the diagram check infers, so a Sum shows the unit it passes on);
every subsystem is a framed box (a Graphviz cluster) around its inner blocks, nested as the
subsystems are.

Without Graphviz's ``dot`` program, writing SVG or PNG stops with :class:`DrawError`, which
says how to install it; the DOT text itself needs no program (``draw("d.dot")`` or
:func:`to_dot`). A plain fallback drawing was not built on purpose: a diagram with feedback
needs a real layout engine to be readable, and a second, worse picture would look like a
finished one.
"""

from __future__ import annotations

import html
import shutil
from pathlib import Path
from typing import TYPE_CHECKING

from nnpid_cosim.errors import NnpidCosimError

from ..blocks.base import Block, Port
from ..blocks.log_signals import log_interface
from .errors import DiagramError
from .subsystem import Subsystem

if TYPE_CHECKING:
    from .core import Diagram

__all__ = ["DrawError", "FORMATS", "draw", "svg_text", "to_dot"]

#: file suffixes :func:`draw` writes (".dot" and ".gv" without Graphviz's program)
FORMATS = (".svg", ".png", ".pdf", ".dot", ".gv")


class DrawError(NnpidCosimError, RuntimeError):
    """A diagram cannot be drawn (no ``dot`` program, an unknown format)."""


def _label(name: str, block: Block, units: dict[str, str]) -> str:
    """An HTML-like Graphviz label: name and type, inputs left, outputs right."""
    esc = html.escape
    ins = list(block.input_ports.items())
    outs = list(block.output_ports.items())
    interface = log_interface(block)  # declared log_ports, or a controller's diagnostics
    logs = [] if interface is None else list(interface[0].items())
    rows = max(len(ins), len(outs), 1)
    short = name.rsplit(".", 1)[-1]
    period = block.sample_period
    sampled = f" &#183; T = {period:g} s" if period else ""
    cells = [
        f'<TR><TD COLSPAN="2" BGCOLOR="#dde6f0"><B>{esc(short)}</B><BR/>'
        f'<FONT POINT-SIZE="9">{esc(type(block).__name__)}{sampled}</FONT></TD></TR>'
    ]
    for i in range(rows):
        left = right = '<TD BORDER="0"> </TD>'
        if i < len(ins):
            left = f'<TD PORT="i{i}" ALIGN="LEFT">{esc(ins[i][0])}</TD>'
        if i < len(outs):
            right = f'<TD PORT="o{i}" ALIGN="RIGHT">{esc(outs[i][0])}</TD>'
        cells.append(f"<TR>{left}{right}</TR>")
    if logs:
        listed = ", ".join(esc(s) for s, _ in logs)
        cells.append(
            f'<TR><TD COLSPAN="2" BORDER="0"><FONT POINT-SIZE="8" COLOR="#666666">'
            f"logged: {listed}</FONT></TD></TR>"
        )
    return (
        '<<TABLE BORDER="1" CELLBORDER="1" CELLSPACING="0" CELLPADDING="3">'
        + "".join(cells)
        + "</TABLE>>"
    )


def _wire_label(port: Port, unit: str) -> str:
    unit = unit or port.unit or "1"
    return f"[{port.width}] {unit}"


def _dot_source(diagram: Diagram, title: str | None = None):  # -> graphviz.Digraph
    try:
        import graphviz
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise DrawError("drawing needs the Python package graphviz: pip install graphviz") from exc
    blocks, connections, _ = diagram.flat()
    try:
        units = diagram._compile(None).units  # inferred units and widths
    except DiagramError:
        units = {}  # an inconsistent diagram is drawn with its declared units
    g = graphviz.Digraph("diagram", graph_attr={"rankdir": "LR", "fontname": "Helvetica",
                         "nodesep": "0.4", "ranksep": "0.7"},  # fmt: skip
                         node_attr={"shape": "plaintext", "fontname": "Helvetica",
                                    "fontsize": "10"},  # fmt: skip
                         edge_attr={"fontname": "Helvetica", "fontsize": "8"})  # fmt: skip
    if title:
        g.attr(label=title, labelloc="t", fontsize="12")

    def add(graph, d: Diagram, prefix: str) -> None:
        for name, block in d.blocks.items():
            full = prefix + name
            if isinstance(block, Subsystem):
                with graph.subgraph(name=f"cluster_{full}") as c:
                    c.attr(label=f"{name} (Subsystem)", style="rounded", color="#4a6fa5",
                           fontsize="10")  # fmt: skip
                    add(c, block.inner, full + ".")
            else:
                graph.node(full, label=_label(full, block, units))

    add(g, diagram, "")
    crossings = _crossings(diagram, "")
    for c in connections:
        src, dst = blocks.get(c.src_block), blocks.get(c.dst_block)
        if src is None or dst is None:
            continue
        outs, ins = list(src.output_ports), list(dst.input_ports)
        if c.src_port not in outs or c.dst_port not in ins:
            continue
        port = src.output_ports[c.src_port]
        label = _wire_label(port, units.get(c.source_port, ""))
        if c.element is not None:
            label = f"element {c.element} of " + label
        via = crossings.get(("out", c.src_block, c.src_port), []) + crossings.get(
            ("in", c.dst_block, c.dst_port), []
        )
        if via:
            label += "\n" + " > ".join(via)
        g.edge(
            f"{c.src_block}:o{outs.index(c.src_port)}:e",
            f"{c.dst_block}:i{ins.index(c.dst_port)}:w",
            label=label,
        )
    return g


def _crossings(diagram: Diagram, prefix: str) -> dict[tuple[str, str, str], list[str]]:
    """The subsystem ports a flat wire end passes: ``("in", block, port) -> ["ctl.r"]``."""
    found: dict[tuple[str, str, str], list[str]] = {}
    for name, block in diagram.blocks.items():
        if not isinstance(block, Subsystem):
            continue
        full = prefix + name
        for p in block.input_map:
            for ib, ip in block.flat_inputs(p):
                found.setdefault(("in", f"{full}.{ib}", ip), []).insert(0, f"{full}.{p}")
        for p in block.output_map:
            ib, ip = block.flat_output(p)
            found.setdefault(("out", f"{full}.{ib}", ip), []).append(f"{full}.{p}")
        for key, names in _crossings(block.inner, full + ".").items():
            found.setdefault(key, [])
            found[key] = (names + found[key]) if key[0] == "out" else (found[key] + names)
    return found


def svg_text(diagram: Diagram, title: str | None = None) -> str | None:
    """The picture as SVG text (laid out by ``dot``), or None when ``dot`` is not installed
    (``Diagram._repr_svg_``: the notebook then shows the text repr)."""
    if shutil.which("dot") is None:
        return None
    return _dot_source(diagram, title).pipe(format="svg").decode("utf-8")


def to_dot(diagram: Diagram, title: str | None = None) -> str:
    """The Graphviz DOT text of ``diagram`` (no Graphviz program needed)."""
    return _dot_source(diagram, title).source


def draw(diagram: Diagram, path: str | Path, title: str | None = None) -> Path:
    """Write a picture of ``diagram`` to ``path``; the suffix chooses the format.

    Parameters
    ----------
    diagram : Diagram
        The diagram (subsystems are drawn as framed boxes around their blocks).
    path : str or Path
        ``.svg``, ``.png`` or ``.pdf`` (laid out by Graphviz's ``dot``), or ``.dot``/``.gv``
        (the DOT text).
    title : str, optional
        A title above the drawing.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    DrawError
        For another suffix, or when ``dot`` is not installed (the message says how).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise DrawError(
            f"cannot draw to {path.name!r}: the suffix must be one of {', '.join(FORMATS)}"
        )
    g = _dot_source(diagram, title)
    if suffix in (".dot", ".gv"):
        path.write_text(g.source)
        return path
    if shutil.which("dot") is None:
        raise DrawError(
            f"drawing {path.name} needs Graphviz's 'dot' program, which is not on PATH: "
            "install Graphviz (Debian/Ubuntu: apt-get install graphviz; macOS: brew install "
            f"graphviz; conda: conda install graphviz), or write the DOT text with "
            f"draw('{path.with_suffix('.dot').name}') and lay it out elsewhere"
        )
    if suffix == ".png":
        g.attr(dpi="150")
    data = g.pipe(format=suffix[1:])
    path.write_bytes(data)
    return path
