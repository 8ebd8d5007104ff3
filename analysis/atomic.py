"""Atomic writes for every output of the command line: a file is complete or absent.

Each writer writes into a hidden temporary file beside the target
(``.NAME.PID.partial``) and renames it over the target (:func:`os.replace`, atomic on one
file system) only when the writing finished. An interruption (Ctrl-C: KeyboardInterrupt)
or an error in between removes the temporary file and leaves the target as it was: never a
half-written table, CSV or figure under its final name.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path", "atomic_write_text"]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, keep_suffix: bool = False) -> Iterator[Path]:
    """A temporary path to write ``path``'s content into; renamed to ``path`` on success.

    Parameters
    ----------
    path : path-like
        The final file. Its folder must exist.
    keep_suffix : bool
        Give the temporary file the target's suffix (``.NAME.PID.partial.svg``), for a
        writer that infers the format from the name (a drawing, a zip writer's checks).

    Yields
    ------
    Path
        ``.NAME.PID.partial`` in the same folder (its suffix is not the target's unless
        ``keep_suffix``: a writer that infers the format from the name, such as
        ``Figure.savefig``, needs it given).

    Examples
    --------
    >>> with atomic_path(folder / "rows.csv") as tmp:  # doctest: +SKIP
    ...     tmp.write_text("a,b\\n1,2\\n")
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.partial")
    if keep_suffix:
        tmp = tmp.with_name(tmp.name + path.suffix)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_path`); return the path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding=encoding)
    return path
