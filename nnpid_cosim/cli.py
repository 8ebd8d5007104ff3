"""The ``nnpid-cosim`` command line.

Each subcommand lives in its own module ``nnpid_cosim.commands.<name>`` with two
functions, ``add_arguments(parser)`` and ``run(args) -> int``; this module only routes.
Exit status: 0 on success (also when stdout is a pipe closed early, as by ``| head``: the
command ends quietly), 2 on a usage error (bad arguments, a bad diagram file or bad
settings: nothing was run), 1 when a run fails, 130 on Ctrl-C. Errors go to stderr as one or
two plain lines: ``nnpid-cosim COMMAND: error: ...`` for usage errors, ``nnpid-cosim COMMAND:
ErrorType: ...`` then what was kept (the exception's notes) and the ``--debug`` hint for run
failures (a diagram with several problems lists one per line); ``--debug`` shows the
traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from .commands import UsageError

__all__ = ["main", "COMMANDS", "UsageError"]

#: subcommand name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "reproduce": (
        "nnpid_cosim.commands.reproduce",
        "run the paper's experiments; write metrics, Table 1, figures, traces",
    ),
    "simulate": (
        "nnpid_cosim.commands.simulate",
        "run a diagram file, or one scenario with one controller, and write a CSV",
    ),
    "sweep": (
        "nnpid_cosim.commands.sweep",
        "run a campaign over seeds and conditions from a TOML spec (local pool or Dask)",
    ),
    "analyze": (
        "nnpid_cosim.commands.analyze",
        "poles, margins and Bode plots of the PID loops at each scenario's target",
    ),
    "build-fmu": (
        "nnpid_cosim.commands.build_fmu",
        "build RobotArm4.fmu or a controller FMU (FMI 2.0 or 3.0)",
    ),
    "draw": ("nnpid_cosim.commands.draw", "draw a diagram file as SVG, PNG or PDF (Graphviz)"),
    "tune": ("nnpid_cosim.commands.tune", "tune a controller's settings (Optuna, equal budget)"),
    "studio": ("nnpid_cosim.commands.studio", "edit, run and watch a diagram file in the browser"),
}


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (``PROG: error: ... (see PROG --help)``), exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with one subparser per command."""
    parser = _Parser(
        prog="nnpid-cosim",
        description="NNPID-AC controllers, a 4-joint robot-arm plant (CasADi and FMU) and a "
        "fixed-step co-simulation master.",
    )
    parser.add_argument("--debug", action="store_true", help="show the full traceback on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=help_text, description=module.__doc__)
        p.add_argument(
            "--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS
        )
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        print(f"nnpid-cosim: error: give a command: {', '.join(COMMANDS)} "
              "(see nnpid-cosim --help)", file=sys.stderr)  # fmt: skip
        return 2
    from .errors import show_warnings_as_notes

    show_warnings_as_notes()
    try:
        status = int(args._module.run(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return status
    except BrokenPipeError:  # `nnpid-cosim ... | head`: the reader has had enough
        _silence_stdout()
        return 0
    except UsageError as exc:
        if args.debug:
            raise
        print(f"nnpid-cosim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"nnpid-cosim {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the CLI boundary turns failures into one line
        if args.debug:
            raise
        print(f"nnpid-cosim {args.command}: {_describe(exc)}", file=sys.stderr)
        notes = [str(n) for n in getattr(exc, "__notes__", ())]
        print("; ".join([*notes, "run with --debug for the traceback"]), file=sys.stderr)
        return 1


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that Python's final flush does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # stdout without a file descriptor
        pass


def _describe(exc: BaseException) -> str:
    """``ErrorType: message``; for an OSError ``ErrorType: what: path`` without the errno."""
    if isinstance(exc, OSError) and exc.strerror and exc.filename is not None:
        return f"{type(exc).__name__}: {exc.strerror}: {exc.filename}"
    return f"{type(exc).__name__}: {exc}"


if __name__ == "__main__":  # pragma: no cover
    # run the package's module, not this __main__ copy
    from nnpid_cosim.cli import main as _main

    sys.exit(_main())
