"""Draw a diagram file: ``draw DIAGRAM.toml --out d.svg`` (or .png, .pdf, .dot).

Blocks with their names, types and named ports, wires labelled with width and unit, and
subsystems as framed boxes, laid out by Graphviz's ``dot`` (the Debian package graphviz).
A bad diagram file exits with status 2; a missing ``dot`` program exits with status 2 and
says how to install it (``--out d.dot`` writes the DOT text without it).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from nnpid_cosim.cli import UsageError

from . import build_missing_fmus
from .outputs import refuse_inputs_as_outputs, write_atomically

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``draw`` arguments to ``parser``."""
    parser.add_argument("diagram", type=Path, metavar="DIAGRAM.toml", help="diagram file")
    parser.add_argument(
        "--out",
        type=Path,
        metavar="FILE",
        help="picture to write: .svg, .png, .pdf or .dot (default: DIAGRAM.svg beside the file)",
    )
    parser.add_argument("--title", help="title above the drawing (default: the description)")


def run(args: argparse.Namespace) -> int:
    """Entry point of ``nnpid-cosim draw``."""
    from nnpid_cosim.diagram.draw import DrawError
    from nnpid_cosim.files.diagram_file import DiagramFileError, load_diagram

    build_missing_fmus()  # a file may name the project's FMU before it is built
    try:
        loaded = load_diagram(args.diagram)
    except DiagramFileError as exc:
        raise UsageError(str(exc)) from None
    out = args.out if args.out is not None else args.diagram.with_suffix(".svg")
    refuse_inputs_as_outputs({"--out": out}, [("the diagram file", args.diagram)])
    title = args.title if args.title is not None else (loaded.description or None)
    try:
        path = write_atomically(
            out, lambda tmp: loaded.diagram.draw(tmp, title=title), keep_suffix=True
        )
    except DrawError as exc:
        raise UsageError(str(exc).replace(f".{out.name}.{os.getpid()}.partial", "")) from None
    print(f"written: {path}")
    return 0
