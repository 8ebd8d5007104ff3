"""The ``[fmu]`` table of a diagram file: the boundary ports of the diagram exported as an FMU.

::

    [fmu]
    inputs = ["arm.u"]                  # input ports no connection drives: FMU inputs
    outputs = ["arm.q", "ctl.u[2]"]     # output ports, elements (1-based), logged signals

``nnpid-cosim build-fmu DIAGRAM.toml`` (:mod:`nnpid_cosim.fmus.diagram_fmu`) makes these the
FMU's inputs and outputs. Without the table the FMU has no inputs and its outputs are the
``[run] record`` signals (every output port without ``record``). Here only the table's form
is checked (two lists of strings, no other key); the names are checked against the diagram
when the FMU is built, which lists the accepted ones.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from nnpid_cosim.errors import choice_message

__all__ = ["FMU_KEYS", "FmuPorts", "parse_fmu_table"]

#: the accepted keys of ``[fmu]``
FMU_KEYS = ("inputs", "outputs")


@dataclass(frozen=True)
class FmuPorts:
    """The declared boundary ports of a diagram (``[fmu]``).

    Attributes
    ----------
    inputs : tuple of str
        ``"block.port"`` input ports that become FMU inputs (default: none).
    outputs : tuple of str, or None
        ``"block.port"``, ``"block.port[i]"`` or logged ``"block.signal"`` names that become
        FMU outputs; None: the ``[run] record`` signals.
    """

    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] | None = None


def parse_fmu_table(table: Any, error: Any) -> FmuPorts:
    """The :class:`FmuPorts` of a ``[fmu]`` table.

    Parameters
    ----------
    table : object
        The parsed TOML value of ``fmu``.
    error : callable
        ``error(message, key)`` returns the exception to raise (with the file and line of
        ``key``, None for the table itself).

    Raises
    ------
    Exception
        What ``error`` returns, for a value that is not a table, an unknown key, or a
        value that is not a list of distinct non-empty strings.
    """
    if not isinstance(table, Mapping):
        raise error("'fmu' must be a table [fmu] with inputs = [...] and outputs = [...]", None)
    unknown = [k for k in table if k not in FMU_KEYS]
    if unknown:
        raise error(choice_message("key", unknown[0], FMU_KEYS, where=" in [fmu]"), unknown[0])
    lists: dict[str, tuple[str, ...]] = {}
    for key in FMU_KEYS:
        if key not in table:
            continue
        value = table[key]
        if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
            raise error(f'[fmu] {key} must be a list of "block.port" strings, got {value!r}', key)
        twice = sorted({v for v in value if value.count(v) > 1})
        if twice:
            raise error(f"[fmu] {key} names {twice[0]!r} twice; name each port once", key)
        lists[key] = tuple(value)
    return FmuPorts(lists.get("inputs", ()), lists.get("outputs"))
