"""The one trace schema of a closed-loop run, and its writer and reader.

Inside the package a run's signals are SI (rad, V, s); a trace file is an edge, written for
people and spreadsheets in degrees. Its columns (:data:`TRACE_SCHEMA`)::

    t            s    sample time t_k = k h
    r1 .. r4     deg  reference of joints 1-4
    q1 .. q4     deg  joint angles
    u1 .. u4     V    drive commands

``reproduce`` (``traces/<scenario>_<controller>_seed<k>.csv``) and ``sweep`` (with
``traces = true``: ``traces/<run_id>.csv``) write every trace through :func:`write_trace`
(to a temporary name, then renamed: a trace file is complete or absent), and
:func:`read_trace` reads one back into radians.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from .constants import N_JOINTS

__all__ = ["TRACE_SCHEMA", "TRACE_COLUMNS", "trace_array", "write_trace", "read_trace"]

#: Column -> (unit, meaning) of a trace file, in column order.
TRACE_SCHEMA: dict[str, tuple[str, str]] = {
    "t": ("s", "sample time"),
    **{f"r{j}": ("deg", f"reference of joint {j}") for j in range(1, N_JOINTS + 1)},
    **{f"q{j}": ("deg", f"angle of joint {j}") for j in range(1, N_JOINTS + 1)},
    **{f"u{j}": ("V", f"drive command of joint {j}") for j in range(1, N_JOINTS + 1)},
}

#: The column names of a trace file, in order.
TRACE_COLUMNS: tuple[str, ...] = tuple(TRACE_SCHEMA)


#: Columns of a trace array that are angles (rad inside, degrees in the file).
_ANGLES = slice(1, 9)


def trace_array(run: Any) -> np.ndarray:
    """The ``(N, 13)`` trace of a run in SI units: t (s), r1..r4, q1..q4 (rad), u1..u4 (V).

    Parameters
    ----------
    run : ScenarioRun
        Anything with ``time`` (N,), ``r``, ``q``, ``u`` (N, 4) in SI units.
    """
    return np.column_stack([run.time, run.r, run.q, run.u]).astype(float)


def write_trace(path: str | os.PathLike, trace: np.ndarray) -> Path:
    """Write a ``(N, 13)`` SI trace (from :func:`trace_array`) to ``path``, atomically.

    The angles are converted to degrees here, at the edge; values carry 10 significant
    digits. Returns the path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    data = np.array(trace, dtype=float).reshape(-1, len(TRACE_COLUMNS))
    data[:, _ANGLES] = np.degrees(data[:, _ANGLES])
    # the bytes of np.savetxt(fmt="%.10g", delimiter=","), a quarter faster: Python floats
    # format faster than numpy scalars
    row = ",".join(["%.10g"] * data.shape[1])
    lines = [",".join(TRACE_COLUMNS), *(row % tuple(r) for r in data.tolist())]
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, path)
    return path


def read_trace(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """A trace file back in SI units: ``t`` (N,) s, ``r``, ``q`` (N, 4) rad, ``u`` (N, 4) V.

    Raises ValueError naming the file when a column is missing or a value is not a number.
    """
    with open(path, encoding="utf-8") as handle:
        names = handle.readline().strip().split(",")
        missing = [c for c in TRACE_COLUMNS if c not in names]
        if missing:
            raise ValueError(f"{path}: not a trace file: no column {missing[0]!r}")
        try:
            with warnings.catch_warnings():  # a header without rows: an empty trace
                warnings.simplefilter("ignore", UserWarning)
                table = np.loadtxt(handle, delimiter=",", ndmin=2)
        except ValueError as exc:
            raise ValueError(f"{path}: not a trace file: {exc}") from None
    if table.size == 0:
        table = np.empty((0, len(names)))
    if table.shape[1] != len(names):
        raise ValueError(
            f"{path}: not a trace file: {table.shape[1]} values a row for {len(names)} columns"
        )
    data = {name: table[:, k] for k, name in enumerate(names)}

    def columns(prefix: str) -> np.ndarray:
        return np.column_stack([data[f"{prefix}{j}"] for j in range(1, N_JOINTS + 1)])

    return {
        "t": np.atleast_1d(data["t"]),
        "r": np.radians(columns("r")),
        "q": np.radians(columns("q")),
        "u": columns("u"),
    }
