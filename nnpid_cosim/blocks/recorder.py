"""The Recorder: a sink that keeps its inputs (Simulink's To Workspace / Scope).

The master already records every output port (``Diagram.run`` returns them); a Recorder is
for keeping a chosen set of signals under names of your own, or at a slower rate
(``sample_period``), and for reading them from the block after the run.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ._util import check_width
from .base import Block, Port

__all__ = ["Recorder"]


class Recorder(Block):
    """Record the inputs at every update.

    Parameters
    ----------
    ports : mapping of name to width, or sequence of names
        The input ports (``{"q": 4, "u": 4}``, or ``["y"]`` for width 1 each).
    units : mapping of name to unit, optional
        Units of the ports; default ``""``: inherited from the wire (any signal).
    sample_period : float, optional
        Record every T seconds (a multiple of the master's step) instead of every step.

    Ports
    -----
    in: one per entry of ``ports``; out: none.

    States: the recorded samples. Maths: at every update time ``t_k`` the block stores
    ``(t_k, u(t_k))``. It has direct feedthrough so that the final sample ``t_end`` (which is
    never stepped) is recorded too; a repeated call at the same ``t`` overwrites the sample,
    so ``outputs`` stays idempotent.

    After a run, ``rec.time`` and ``rec["q"]`` (shape ``(n,)`` for width 1, ``(n, width)``
    otherwise) hold the data; :meth:`initialize` clears it.
    """

    direct_feedthrough = True

    def __init__(
        self,
        ports: Mapping[str, int] | Sequence[str] = ("u",),
        *,
        units: Mapping[str, str] | None = None,
        sample_period: float | None = None,
    ) -> None:
        widths = dict(ports) if isinstance(ports, Mapping) else {str(p): 1 for p in ports}
        if not widths:
            raise ValueError("Recorder needs at least one port")
        units = dict(units or {})
        unknown = set(units) - set(widths)
        if unknown:
            raise ValueError(f"Recorder units given for unknown ports {sorted(unknown)}")
        self.input_ports = {
            name: Port(check_width(w, f"Recorder width of {name!r}"), units.get(name, ""))
            for name, w in widths.items()
        }
        self.output_ports: dict[str, Port] = {}
        self.sample_period = sample_period
        self._t: list[float] = []
        self._data: dict[str, list[np.ndarray]] = {name: [] for name in widths}

    def initialize(self, t0: float) -> None:
        self._t = []
        self._data = {name: [] for name in self.input_ports}

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        if self._t and self._t[-1] == t:
            for name, values in self._data.items():
                values[-1] = np.array(inputs[name], dtype=float)
            return {}
        self._t.append(t)
        for name, values in self._data.items():
            values.append(np.array(inputs[name], dtype=float))
        return {}

    def symbolic_step(self, h: float, *, inline: bool = False) -> Any:
        """The accelerated form: no outputs, no state; after the loop the master hands the
        recorded inputs of every tick back (``extra["replay_inputs"]``), so ``rec.time`` and
        ``rec["q"]`` hold what the normal mode records."""
        from .symbolic_step import SymbolicStep

        def replay(times: np.ndarray, inputs: Mapping[str, np.ndarray]) -> None:
            self._t = [float(t) for t in times]
            self._data = {name: list(np.array(inputs[name], dtype=float)) for name in self._data}

        widths = tuple((n, p.width) for n, p in self.input_ports.items())
        return SymbolicStep(
            ("Recorder", widths), np.zeros(0), np.zeros(0), lambda t, x, p, ins, tab: {},
            extra={"replay_inputs": replay},
        )  # fmt: skip

    @property
    def time(self) -> np.ndarray:
        """Times (s) of the recorded samples."""
        return np.array(self._t)

    @property
    def ports(self) -> list[str]:
        """Names of the recorded ports."""
        return list(self.input_ports)

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._data:
            raise KeyError(f"Recorder has no port {name!r}; ports: {', '.join(self._data)}")
        width = self.input_ports[name].width
        if not self._data[name]:
            return np.empty((0,) if width == 1 else (0, width))
        values = np.vstack(self._data[name])
        return values[:, 0] if width == 1 else values

    def to_csv(self, path: str | Path) -> Path:
        """Write ``time`` and every port (``name[i]`` columns, 1-based) to a CSV file."""
        header = ["time"]
        columns = [self.time[:, None]]
        for name, port in self.input_ports.items():
            header += [name] if port.width == 1 else [f"{name}[{i + 1}]" for i in range(port.width)]
            columns.append(self[name].reshape(len(self._t), port.width))
        table = np.hstack(columns)
        path = Path(path)
        with path.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(header)
            writer.writerows([[repr(float(v)) for v in row] for row in table])
        return path
