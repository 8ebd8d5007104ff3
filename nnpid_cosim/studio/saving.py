"""Saving and exporting the studio's document: ``to_toml``, ``draw`` (SVG) and ``to_ssp``.

Save is :func:`~nnpid_cosim.files.diagram_toml.diagram_to_toml` of the diagram the loader built
from the document, with the document's ``[layout]``: a file saved by the studio (or by
``Diagram.to_toml``) opens and saves again to the same bytes, and runs in ``simulate`` as
in the studio. A document the loader refuses is not saved.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

from nnpid_cosim.errors import NnpidCosimError, check_choice

from ..files.diagram_toml import DiagramSaveError, diagram_to_toml
from .document import DocumentError, check_document, ordered_layout
from .workspace import Workspace

__all__ = ["EXPORT_FORMATS", "SaveError", "export_document", "save_document", "saved_text"]

#: export formats: the file suffix each one writes
EXPORT_FORMATS = {"svg": ".svg", "ssp": ".ssp"}


class SaveError(NnpidCosimError, ValueError):
    """The document cannot be saved or exported; the message says why."""


def saved_text(document: Any, workspace: Workspace, base_dir: Path) -> str:
    """The file text the studio saves for ``document`` (``to_toml`` with the layout).

    Raises
    ------
    SaveError
        The loader refused the document, or a block cannot be written.
    """
    checked = check_document(document, workspace, base_dir)
    if checked.loaded is None:
        raise SaveError(f"not saved: {checked.problems[0]['message']}")
    loaded = checked.loaded
    mode = document.get("run", {}).get("mode")
    try:
        return diagram_to_toml(
            loaded.diagram,
            t_end=loaded.t_end,
            record=loaded.record,
            description=loaded.description,
            mode=None if mode is None else loaded.mode,
            base=base_dir,
            layout=ordered_layout(document),
        )
    except (DiagramSaveError, DocumentError) as exc:
        raise SaveError(f"not saved: {exc}") from None


def _write_atomically(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_document(document: Any, workspace: Workspace, relative: str) -> dict[str, Any]:
    """Write ``document`` to the workspace file ``relative`` (``.toml``), atomically.

    Returns
    -------
    dict
        ``{"path": relative path, "bytes": size, "text": the file text}``.
    """
    path = workspace.resolve(relative, must_exist=False, suffix=".toml")
    if not path.parent.is_dir():
        raise SaveError(f"not saved: the folder of {relative!r} does not exist")
    text = saved_text(document, workspace, path.parent)
    data = text.encode("utf-8")
    _write_atomically(path, data)
    return {"path": workspace.relative(path), "bytes": len(data), "text": text}


def export_document(
    document: Any, workspace: Workspace, relative: str, fmt: str, base_dir: Path
) -> dict[str, Any]:
    """Export ``document`` as ``fmt`` (``"svg"``: :meth:`Diagram.draw`; ``"ssp"``:
    :meth:`Diagram.to_ssp`) to the workspace file ``relative``.

    Raises
    ------
    SaveError
        An unknown format, a document the loader refuses, or the exporter's refusal (an SSP
        of blocks other than FMUs and constants; no Graphviz for SVG).
    """
    check_choice("export format", fmt, EXPORT_FORMATS, error=SaveError)
    path = workspace.resolve(relative, must_exist=False, suffix=EXPORT_FORMATS[fmt])
    checked = check_document(document, workspace, base_dir)
    if checked.loaded is None:
        raise SaveError(f"not exported: {checked.problems[0]['message']}")
    loaded = checked.loaded
    try:
        if fmt == "svg":
            loaded.diagram.draw(path, title=loaded.description or None)
        else:
            loaded.diagram.to_ssp(path, t_end=loaded.t_end)
    except (ValueError, OSError, RuntimeError) as exc:
        raise SaveError(f"not exported: {type(exc).__name__}: {exc}") from None
    return {"path": workspace.relative(path), "bytes": path.stat().st_size}
