"""Subsystem includes that never recurse without end: a file that includes itself, two
files that include each other, or nesting deeper than :data:`MAX_DEPTH` levels is refused
with the chain of files (or of inline subsystems) named, before Python's RecursionError.

:func:`including` is entered around the load of an included file; the chain of the files
being loaded lives in a :class:`contextvars.ContextVar` (per thread and task), so nothing
outlives the load.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterator
from pathlib import Path

from nnpid_cosim.errors import NnpidCosimError

__all__ = ["MAX_DEPTH", "IncludeError", "check_inline_depth", "including"]

#: the deepest subsystem nesting a diagram file may have (files and inline tables)
MAX_DEPTH = 32

_CHAIN: contextvars.ContextVar[tuple[Path, ...]] = contextvars.ContextVar(
    "nnpid_cosim_include_chain", default=()
)


class IncludeError(NnpidCosimError, ValueError):
    """A recursive or over-deep include (the message names the chain)."""


def _names(chain: tuple[Path, ...]) -> str:
    return " -> ".join(p.name for p in chain)


@contextlib.contextmanager
def including(parent: str | Path, path: str | Path) -> Iterator[None]:
    """Load ``path``, included by ``parent``, inside this block; IncludeError when it is
    already being loaded (a cycle) or the chain would exceed :data:`MAX_DEPTH` files."""
    chain = _CHAIN.get() or (Path(parent).resolve(),)
    target = Path(path).resolve()
    if target in chain:
        raise IncludeError(
            f"subsystem file {Path(path).name} includes itself through the chain "
            f"{_names((*chain, target))}; a subsystem file cannot contain itself"
        )
    if len(chain) >= MAX_DEPTH:
        raise IncludeError(
            f"subsystem files nested {len(chain) + 1} deep ({_names((*chain, target))}); "
            f"the limit is {MAX_DEPTH} levels"
        )
    token = _CHAIN.set((*chain, target))
    try:
        yield
    finally:
        _CHAIN.reset(token)


def check_inline_depth(prefix: str) -> None:
    """IncludeError when an inline subsystem at ``prefix`` (``"a.b.c."``) is nested
    deeper than :data:`MAX_DEPTH` levels (the chain of blocks named)."""
    names = [n for n in prefix.split(".") if n]
    if len(names) > MAX_DEPTH:
        shown = ".".join(names[:3]) + " ... " + ".".join(names[-2:])
        raise IncludeError(
            f"inline subsystems nested {len(names)} deep ({shown}); the limit is {MAX_DEPTH} levels"
        )
