"""The one parser of element names, ``"name[i]"``: element ``i`` of the vector ``name``.

The signals, ports, CSV columns, FMU variables, python-control labels and logged
diagnostics of the project name one element of a vector ``name[i]``, as FMI's structured
names do: ``arm.q[2]`` is the second joint angle. :func:`split_element` reads such a name
(the base is everything before the last ``[digits]``, never empty; the index as written,
so python-control's 0-based ``u[0]`` reads as index 0); :func:`element_offset` checks a
1-based index against the width of the vector and refuses any other, naming the accepted
range.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

__all__ = ["element_base", "element_offset", "group_elements", "split_element"]

_ELEMENT = re.compile(r"^(.+)\[(\d+)\]$")


def split_element(name: str) -> tuple[str, int | None]:
    """``"q[2]"`` -> ``("q", 2)``; ``"q"`` (no index) -> ``("q", None)``.

    A name is an element when it ends in ``[`` decimal digits ``]`` after a non-empty base;
    any other name (``"q[x]"``, ``"[2]"``, ``"q[2]x"``) is a whole name, its own base.

    Parameters
    ----------
    name : str
        The name as written.

    Returns
    -------
    (str, int or None)
        The base and the index as written (not checked against a width).
    """
    m = _ELEMENT.match(name)
    return (m.group(1), int(m.group(2))) if m else (name, None)


def element_base(name: str) -> str:
    """``"u[3]"`` -> ``"u"``; a name without an index is its own base."""
    return split_element(name)[0]


def group_elements(names: Iterable[str]) -> dict[str, list[str]]:
    """``["u[1]", "u[2]", "t"]`` -> ``{"u": ["u[1]", "u[2]"], "t": ["t"]}``: the names by
    base, in the order given."""
    groups: dict[str, list[str]] = {}
    for n in names:
        groups.setdefault(element_base(n), []).append(n)
    return groups


def element_offset(name: str, width: int) -> int:
    """The 0-based offset of the element ``name`` (``"q[i]"``, 1-based) in a vector of
    ``width`` elements: ``i - 1``.

    Raises
    ------
    KeyError
        When ``name`` has no index, or its index is outside ``1..width``:
        ``'q[5]': q has elements 1..4 (1-based)``.
    """
    base, index = split_element(name)
    if index is None:
        raise KeyError(f"{name!r} names no element: write {base}[i] with i in 1..{width}")
    if not 1 <= index <= width:
        raise KeyError(f"{name!r}: {base} has elements 1..{width} (1-based)")
    return index - 1
