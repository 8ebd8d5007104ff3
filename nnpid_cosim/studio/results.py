"""The results page's data: a ``reproduce`` output folder of the workspace.

A folder written by ``nnpid-cosim reproduce`` (docs/architecture.md section 7) holds
``report.md``, ``table1.md``, ``claims.md``, the figures (``*.png``) and the traces
(``traces/*.csv``). :func:`results_folder` lists them with the Markdown texts;
:func:`trace_data` reads one trace (:func:`nnpid_cosim.traces.read_trace`, back in radians)
as scope data, on demand.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .runner import _finite_list
from .workspace import Workspace, WorkspaceError

__all__ = ["results_folder", "trace_data"]

_TEXTS = ("report.md", "table1.md", "claims.md")
_FIGURES = (".png", ".svg")


def _read(path: Path) -> str | None:
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None


def results_folder(workspace: Workspace, relative: str) -> dict[str, Any]:
    """The Markdown texts, figures and traces of the output folder ``relative``.

    Returns
    -------
    dict
        ``{"path", "texts": {"report.md": text or None, ...}, "figures": [paths],
        "traces": [paths]}``, paths relative to the workspace.

    Raises
    ------
    WorkspaceError
        ``relative`` is outside the workspace, not a folder, or holds no output of
        ``reproduce`` (none of report.md, table1.md, claims.md).
    """
    folder = workspace.resolve(relative)
    if not folder.is_dir():
        raise WorkspaceError(f"{relative!r} is not a folder")
    texts = {name: _read(folder / name) for name in _TEXTS}
    if not any(texts.values()):
        raise WorkspaceError(
            f"{relative!r} holds no output of `nnpid-cosim reproduce` (no {', '.join(_TEXTS)})"
        )
    figures = sorted(p for p in folder.iterdir() if p.suffix.lower() in _FIGURES)
    traces_dir = folder / "traces"
    traces = sorted(traces_dir.glob("*.csv")) if traces_dir.is_dir() else []
    return {
        "path": workspace.relative(folder),
        "texts": texts,
        "figures": [workspace.relative(p) for p in figures],
        "traces": [workspace.relative(p) for p in traces],
    }


def trace_data(workspace: Workspace, relative: str) -> dict[str, Any]:
    """One trace file as scope data: ``time`` (s) and the signals ``r``, ``q`` (rad) and
    ``u`` (V), four elements each (joints 1-4), as :func:`~.runner.result_data` gives them.

    Raises
    ------
    WorkspaceError
        Outside the workspace, not a ``.csv``, or not a trace file (the missing column).
    """
    from ..traces import read_trace

    path = workspace.resolve(relative, suffix=".csv")
    try:
        trace = read_trace(path)
    except (ValueError, OSError) as exc:
        raise WorkspaceError(f"{relative!r}: {exc}".replace(str(path), relative)) from None
    signals = []
    for key, unit in (("r", "rad"), ("q", "rad"), ("u", "V")):
        data = np.asarray(trace[key], dtype=float).reshape(len(trace["t"]), -1)
        values = [_finite_list(data[:, i]) for i in range(data.shape[1])]
        signals.append({"name": key, "unit": unit, "width": data.shape[1], "values": values})
    time = _finite_list(np.asarray(trace["t"], dtype=float))
    return {"time": time, "complete": True, "signals": signals}
