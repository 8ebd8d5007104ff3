"""The studio: edit, run and watch a diagram file in the browser.

``studio [FILE.toml] [--port N] [--no-browser] [--workspace DIR]`` starts a local server on
127.0.0.1 only, prints ``http://127.0.0.1:N/?token=...`` on standard output (a new random
token every start; every request without it is refused) and opens the browser there. The
studio reads and writes files only inside the workspace (default: the current folder); a
diagram drawn in it is saved as the diagram file that ``simulate``, ``sweep`` and
``build-fmu`` read. Ctrl-C stops the server (exit status 0). See docs/studio.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import UsageError

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``studio`` arguments to ``parser``."""
    parser.add_argument(
        "diagram", nargs="?", type=Path, metavar="FILE.toml",
        help="diagram file to open (inside the workspace)",
    )  # fmt: skip
    parser.add_argument(
        "--port", type=int, default=0, metavar="N", help="port on 127.0.0.1 (default: a free one)"
    )
    parser.add_argument("--no-browser", action="store_true", help="do not open the browser")
    parser.add_argument(
        "--workspace", type=Path, default=Path("."), metavar="DIR",
        help="the folder the studio may read and write (default: the current folder)",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """Entry point of ``nnpid-cosim studio``."""
    from nnpid_cosim.studio.server import serve
    from nnpid_cosim.studio.workspace import Workspace, WorkspaceError

    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port must be in 0..65535, got {args.port}")
    try:
        workspace = Workspace(args.workspace)
        initial = None
        if args.diagram is not None:
            path = args.diagram if args.diagram.is_absolute() else Path.cwd() / args.diagram
            relative = (
                str(path.resolve().relative_to(workspace.root))
                if path.resolve().is_relative_to(workspace.root)
                else str(path)
            )
            initial = workspace.relative(workspace.resolve(relative, suffix=".toml"))
    except WorkspaceError as exc:
        raise UsageError(str(exc)) from None
    try:
        serve(workspace.root, port=args.port, initial=initial, open_browser=not args.no_browser)
    except OSError as exc:
        raise UsageError(str(exc)) from None
    except KeyboardInterrupt:  # uvicorn has shut down, then passes Ctrl-C on: the normal end
        pass
    print("nnpid-cosim studio: stopped", file=sys.stderr)
    return 0
