"""Subcommands of the ``nnpid-cosim`` command line, one module each.

Every command module has ``add_arguments(parser)`` and ``run(args) -> int`` and raises
:class:`UsageError` for bad input; :mod:`nnpid_cosim.cli` routes to them and turns a
UsageError into exit status 2. The commands never import the cli module.
"""

from __future__ import annotations

from pathlib import Path

from nnpid_cosim.errors import NnpidCosimError

__all__ = ["UsageError", "build_missing_fmus"]


class UsageError(NnpidCosimError):
    """Bad command-line input (exit status 2): nothing was run."""


def _build_project_fmu(path: Path) -> Path | None:
    from nnpid_cosim.fmus import build_missing_default

    return build_missing_default(path)


def build_missing_fmus() -> None:
    """Let the diagram files a command loads name the project's RobotArm4.fmu at its default
    path before it is built: a builder that builds it there on demand
    (:func:`nnpid_cosim.fmus.build_missing_default`, imported only when an FMU is missing)
    is registered with :mod:`nnpid_cosim.blocks.missing_files`."""
    from nnpid_cosim.blocks.missing_files import register_builder

    register_builder(_build_project_fmu)
