"""Subcommands of the ``nnpid-cosim`` command line, one module each.

Every command module has ``add_arguments(parser)`` and ``run(args) -> int`` and raises
:class:`UsageError` for bad input; :mod:`nnpid_cosim.cli` routes to them and turns a
UsageError into exit status 2. The commands never import the cli module.
"""

from __future__ import annotations

from nnpid_cosim.errors import NnpidCosimError

__all__ = ["UsageError"]


class UsageError(NnpidCosimError):
    """Bad command-line input (exit status 2): nothing was run."""
