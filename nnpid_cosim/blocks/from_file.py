"""``FromFile``: a source that plays back the columns of a CSV or Parquet file (Simulink's
From File / From Spreadsheet)."""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..element_names import group_elements
from ._util import TIME_TOLERANCE
from .base import Block, Port
from .waveforms import tabulated_step

__all__ = ["FromFile", "INTERPOLATIONS"]

#: How FromFile reads between the file's time points.
INTERPOLATIONS = ("linear", "zoh")


def _groups(names: Sequence[str]) -> dict[str, list[str]]:
    """Columns grouped by signal: ``arm.q[1]`` .. ``arm.q[4]`` are one group ``arm.q``."""
    return group_elements(names)


def _port_name(signal: str) -> str:
    """A port name for a signal name: ``arm.q`` -> ``arm_q``."""
    name = re.sub(r"\W", "_", signal)
    return name if re.match(r"^[A-Za-z_]", name) else f"_{name}"


class FromFile(Block):
    """Play back columns of a file as output ports, interpolated at the sample times.

    Parameters
    ----------
    path : str or path-like
        A ``.csv`` file (a header row, then numbers; a header may carry its unit,
        ``arm.q[1] [rad]``, as ``SimulationResult.to_csv`` writes) or a ``.parquet`` file
        (read with pandas and pyarrow). In a diagram file, relative to the file.
    time_column : str
        The column of the time points (s), nondecreasing (two equal times make a jump).
    columns : mapping of str to (str or list of str), optional
        Port name -> the column, the signal (``"arm.q"`` for ``arm.q[1]`` .. ``arm.q[4]``)
        or the list of columns it plays. Default: every signal of the file but the time,
        one port each, named after it with non-word characters as ``_`` (``arm.q`` ->
        ``arm_q``).
    interpolation : {"linear", "zoh"}
        Linear between the time points, or zero-order hold (the value of the last time
        point at or before t). Before the first and after the last point the end values
        are held.
    unit : str, optional
        Unit of every port; default: the unit of the port's first column in the file
        (``"1"`` when the file gives none).

    Ports
    -----
    out: one port per entry of ``columns``, its width the number of its columns.

    States: none. Maths: ``y(t) = v_j + (t - t_j) / (t_{j+1} - t_j) (v_{j+1} - v_j)`` for
    ``t_j <= t < t_{j+1}`` (linear), ``y(t) = v_j`` (zoh).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        time_column: str = "time",
        columns: Mapping[str, str | Sequence[str]] | None = None,
        interpolation: str = "linear",
        unit: str | None = None,
    ) -> None:
        from nnpid_cosim.signal_table import read_signal_table

        if interpolation not in INTERPOLATIONS:
            raise ValueError(
                f"FromFile interpolation must be one of {', '.join(map(repr, INTERPOLATIONS))}, "
                f"got {interpolation!r}"
            )
        self.path, self.interpolation = Path(path), interpolation
        table = read_signal_table(self.path)
        if time_column not in table.names:
            raise ValueError(
                f"FromFile {self.path}: no time column {time_column!r}; columns: "
                + ", ".join(table.names)
            )
        times = table.column(time_column)
        if not times.size or not np.all(np.isfinite(times)) or np.any(np.diff(times) < 0):
            raise ValueError(f"FromFile {self.path}: the times {time_column!r} must be finite "
                             "and nondecreasing")  # fmt: skip
        groups = _groups([n for n in table.names if n != time_column])
        if columns is None:
            columns = {_port_name(signal): cols for signal, cols in groups.items()}
        self._ports: list[tuple[str, np.ndarray]] = []
        ports = {}
        for port, chosen in columns.items():
            names = groups.get(chosen, [chosen]) if isinstance(chosen, str) else list(chosen)
            try:
                values = np.column_stack([table.column(n) for n in names])
            except KeyError as exc:
                raise ValueError(f"FromFile {self.path}: port {port!r}: {exc.args[0]}") from None
            if not np.all(np.isfinite(values)):
                raise ValueError(f"FromFile {self.path}: port {port!r} has NaN or Inf values")
            self._ports.append((port, values))
            port_unit = table.units.get(names[0], "1") if unit is None else unit
            ports[port] = Port(
                values.shape[1], port_unit, f"{', '.join(names)} from {self.path.name}"
            )
        if not ports:
            raise ValueError(f"FromFile {self.path}: no columns to play besides {time_column!r}")
        self.times = times
        self.input_ports: dict[str, Port] = {}
        self.output_ports = ports

    def _weights(self, t: float) -> tuple[int, float]:
        """The interval ``j`` and the weight of ``v_{j+1}`` at ``t``."""
        times = self.times
        tol = TIME_TOLERANCE * max(1.0, abs(t))
        j = int(np.searchsorted(times, t + tol, side="right")) - 1
        if j < 0:
            return 0, 0.0
        if j >= times.size - 1 or self.interpolation == "zoh":
            return j, 0.0
        return j, (t - times[j]) / (times[j + 1] - times[j])

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        j, w = self._weights(t)
        if w == 0.0:
            return {port: values[j] for port, values in self._ports}
        return {port: values[j] + w * (values[j + 1] - values[j]) for port, values in self._ports}

    def symbolic_step(self, h: float, *, inline: bool = False) -> Any:
        """The accelerated form: the samples tabulated before the loop from :meth:`outputs`."""
        return tabulated_step(self, "FromFile")
