"""What the project's TOML inputs (diagram files, sweep specs) share: finding the line of a
key for an error message (:class:`TomlLocator`) and the keyword arguments a block or
controller factory accepts (:func:`keyword_parameters`).
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["TomlLocator", "keyword_parameters"]


class TomlLocator:
    """Finds the line of a table header, a key or a pattern in a TOML text.

    Parameters
    ----------
    text : str
        The TOML text.
    source : str
        Its name in messages (a path or ``"<string>"``).
    """

    def __init__(self, text: str, source: str) -> None:
        self.lines = text.splitlines()
        self.source = source

    def where(self, line: int | None) -> str:
        """``source:line``, or ``source`` when the line is not known."""
        return f"{self.source}:{line}" if line else self.source

    def line_of(self, *patterns: str) -> int | None:
        """1-based line of the first match of the first pattern (regex) that matches."""
        for pattern in patterns:
            rx = re.compile(pattern)
            for i, line in enumerate(self.lines, start=1):
                if rx.search(line):
                    return i
        return None

    @staticmethod
    def _dotted(keys: Sequence[str]) -> str:
        parts = [rf"(?:\"{re.escape(k)}\"|'{re.escape(k)}'|{re.escape(k)})" for k in keys]
        return r"\s*\.\s*".join(parts)

    def _header(self, table: Sequence[str]) -> int | None:
        """0-based index of the ``[table]`` header line (-1 for the top level)."""
        if not table:
            return -1
        rx = re.compile(r"^\s*\[\s*" + self._dotted(table) + r"\s*\]")
        return next((i for i, line in enumerate(self.lines) if rx.search(line)), None)

    def line(self, table: Sequence[str], keys: Sequence[str] = ()) -> int | None:
        """1-based line of ``keys`` inside ``[table]`` (a dotted key, a sub-table or an
        inline table); else the table's header; None when neither is found."""
        keys = list(keys)
        for split in range(len(keys), -1, -1):  # [grid.nnpid-ac] q = .., [grid] nnpid-ac.q = ..
            start = self._header(list(table) + keys[:split])
            if start is None:
                continue
            rest = keys[split:]
            if not rest:
                return start + 1 if start >= 0 else None
            patterns = [
                re.compile(r"^\s*" + self._dotted(rest[:n]) + r"\s*(?:=|\.)")
                for n in range(len(rest), 0, -1)
            ]
            for i in range(start + 1, len(self.lines)):
                if re.match(r"^\s*\[", self.lines[i]):
                    break
                if any(p.search(self.lines[i]) for p in patterns):
                    return i + 1
        start = self._header(table)
        return start + 1 if start is not None and start >= 0 else None

    def block_line(self, name: str, key: str | None = None) -> int | None:
        """Line of ``[blocks.name]``, or of ``key = ...`` inside that table."""
        return self.line(("blocks", name), () if key is None else (key,))


def keyword_parameters(
    factory: Callable[..., Any], *, follow_kwargs: bool = False
) -> tuple[list[str], list[str], bool]:
    """The keyword arguments a factory accepts: (names, required names, takes ``**kwargs``).

    Parameters
    ----------
    factory : callable
        A function or a class (its ``__init__`` without ``self``).
    follow_kwargs : bool
        For a class whose ``__init__`` passes ``**kwargs`` on, also collect the parameters of
        the ``__init__`` of its bases (up the MRO) until one takes no ``**kwargs``; the last
        element is then whether that one does.
    """
    if follow_kwargs and isinstance(factory, type):
        names: list[str] = []
        required: list[str] = []
        var_kw = False
        for klass in factory.__mro__:
            init = vars(klass).get("__init__")
            if init is None:
                continue
            var_kw = False
            for p in inspect.signature(init).parameters.values():
                if p.kind is p.VAR_KEYWORD:
                    var_kw = True
                elif p.name != "self" and p.kind is not p.VAR_POSITIONAL and p.name not in names:
                    names.append(p.name)
                    if p.default is p.empty:
                        required.append(p.name)
            if not var_kw:
                break
        return names, required, var_kw
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return [], [], True
    accepted, required, var_kw = [], [], False
    for p in sig.parameters.values():
        if p.kind is p.VAR_KEYWORD:
            var_kw = True
        elif p.kind is p.VAR_POSITIONAL:
            continue
        else:
            accepted.append(p.name)
            if p.default is p.empty:
                required.append(p.name)
    return accepted, required, var_kw
