"""Builders of missing files a block reads: how a higher layer builds a file on demand.

A block that reads a file (:class:`~nnpid_cosim.blocks.fmu.FMUBlock`'s FMU) and finds it
missing asks the registered builders, in the order they were registered, for a file at that
path: ``builder(path)`` returns the path of the built file, or None when it does not make
that file. The builders are registered by the layers that know how to build (the block
library imports none of them): :mod:`nnpid_cosim.fmus` registers the build of the project's
``RobotArm4.fmu`` at its default path when it is imported, and the commands that load
diagram files (``simulate``, ``draw``, the studio) register a builder that imports it when a
file is missing (:func:`nnpid_cosim.commands.build_missing_fmus`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

__all__ = ["FileBuilder", "build_missing", "register_builder"]

#: ``builder(path) -> Path | None``: the built file at ``path``, or None (not its file)
FileBuilder = Callable[[Path], "Path | None"]

_BUILDERS: list[FileBuilder] = []


def register_builder(builder: FileBuilder) -> None:
    """Add ``builder`` to the builders asked for a missing file (once: registering the same
    function again changes nothing)."""
    if not callable(builder):
        raise TypeError(f"register_builder: expected a callable builder(path), got {builder!r}")
    if builder not in _BUILDERS:
        _BUILDERS.append(builder)


def build_missing(path: Path) -> Path | None:
    """The file a registered builder makes for the missing ``path``, or None (none does)."""
    for builder in list(_BUILDERS):
        built = builder(path)
        if built is not None:
            return Path(built)
    return None
