"""The files a command writes: never over one of its inputs, each complete or absent.

:func:`refuse_inputs_as_outputs` is called before a command runs: an output path that is
one of the command's inputs (``simulate v.toml --out v.toml``; an FMU the diagram reads)
is a usage error (exit 2) naming both. :func:`write_atomically` writes through
:func:`nnpid_cosim.analysis.atomic.atomic_path`: into a temporary file beside the target,
renamed over it when complete, so a full disk or an interruption leaves the previous file
as it was (never a CSV cut mid-row).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from ..analysis.atomic import atomic_path
from . import UsageError

__all__ = ["diagram_inputs", "refuse_inputs_as_outputs", "save_figure", "write_atomically"]


def _same(a: Path, b: Path) -> bool:
    if a.resolve() == b.resolve():
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def refuse_inputs_as_outputs(
    outputs: Mapping[str, Path | None], inputs: Iterable[tuple[str, Path | None]]
) -> None:
    """Raise :class:`~nnpid_cosim.commands.UsageError` when an output is an input, or two
    outputs are one file.

    Parameters
    ----------
    outputs : mapping of option to path
        The files the command will write (``{"--out": Path("run.csv")}``); None: not given.
    inputs : iterable of (what, path)
        The files it reads (``("the diagram file", Path("v.toml"))``).
    """
    given = [(k, Path(v)) for k, v in outputs.items() if v is not None]
    read = [(k, Path(v)) for k, v in inputs if v is not None]
    for option, path in given:
        for what, source in read:
            if _same(path, source):
                raise UsageError(
                    f"{option} {path} is {what}, which this command reads; refusing to "
                    "overwrite it (write the output to another file)"
                )
    for k, (option, path) in enumerate(given):
        for other, second in given[k + 1 :]:
            if _same(path, second):
                raise UsageError(f"{option} and {other} are the same file ({path}); give two")


def diagram_inputs(diagram: Any) -> list[tuple[str, Path]]:
    """The files a loaded diagram reads while it runs: the FMUs of its FMUBlocks."""
    out = []
    for name, block in diagram.flat()[0].items():
        path = getattr(block, "path", None)
        if path is not None and type(block).__name__ == "FMUBlock":
            out.append((f"the FMU of block {name!r}", Path(path)))
    return out


def write_atomically(
    path: str | os.PathLike[str], write: Callable[[Path], Any], *, keep_suffix: bool = False
) -> Path:
    """Call ``write(tmp)`` on a temporary path beside ``path``, then rename it to ``path``.

    ``keep_suffix`` gives the temporary file the target's suffix (for writers that choose
    the format by the name). On any error the temporary file is removed and ``path`` is as
    it was. Returns ``path``.
    """
    path = Path(path)
    with atomic_path(path, keep_suffix=keep_suffix) as tmp:
        write(tmp)
    return path


def save_figure(fig: Any, path: str | os.PathLike[str], **options: Any) -> Path:
    """``fig.savefig`` to ``path`` atomically, the format from the suffix (default png)."""
    from nnpid_cosim.analysis.figure_files import fixed_metadata

    path = Path(path)
    fmt = path.suffix[1:].lower() or "png"
    options.setdefault("metadata", fixed_metadata(fmt))
    return write_atomically(path, lambda tmp: fig.savefig(tmp, format=fmt, **options))
