"""The sampled signals of a run (:class:`SimulationResult`)."""

from __future__ import annotations

import csv
import html
import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from nnpid_cosim.analysis.atomic import atomic_path, atomic_write_text
from nnpid_cosim.element_names import element_base, element_offset, split_element
from nnpid_cosim.run_status import RunStatus
from nnpid_cosim.signal_table import column_header

__all__ = ["SimulationResult", "sidecar_path"]


def sidecar_path(csv_path: str | Path) -> Path:
    """The JSON sidecar of a result's CSV: ``run.csv`` -> ``run.json`` (units, seeds, step)."""
    csv_path = Path(csv_path)
    return csv_path.with_name(csv_path.stem + ".json")


class SimulationResult:
    """Sampled signals of a run.

    ``result.time`` holds the sample times ``t0 + k*h`` (s); ``result["block.port"]`` the
    output port's values, an array of shape ``(len(time),)`` for a port of width 1 and
    ``(len(time), width)`` otherwise; ``result["block.port[i]"]`` the element ``i``
    (1-based, as in FMI structured names and the CSV columns).

    Attributes
    ----------
    time : numpy.ndarray
        Sample times (s).
    units : dict[str, str]
        Unit of every recorded signal.
    step : float
        Communication step h (s).
    status : RunStatus
        ``ok`` for a run that reached its end time; ``diverged`` or ``failed`` for the
        partial result attached to a :class:`SimulationError` (``diverged``: a
        non-finite signal or a divergence check stopped it).
    complete : bool
        ``status is RunStatus.OK`` (read only).
    wall_time : float
        Wall-clock duration of the run (s).
    seeds : dict[str, int]
        The seed of every random block of the run (learning controllers, measurement noise)
        by its (flattened) name, ``{"ctl.nnpid": 1000}``: a drawn seed (``seed="random"``)
        included, so the run can be repeated. Also written by :meth:`to_csv` to the JSON
        sidecar.
    """

    def __init__(
        self,
        time: np.ndarray,
        data: np.ndarray,
        columns: Mapping[str, tuple[int, int]],
        units: Mapping[str, str],
        *,
        step: float,
        complete: bool = True,
        wall_time: float = float("nan"),
        seeds: Mapping[str, int] | None = None,
        status: RunStatus | str | None = None,
    ) -> None:
        """``status`` (a :class:`RunStatus` or its value) wins over ``complete`` (True:
        ``ok``, False: ``failed``), which is kept for the callers that pass it."""
        self.time = time
        self._data = data
        self._columns = dict(columns)
        self.units = dict(units)
        self.step = step
        if status is None:
            status = RunStatus.OK if complete else RunStatus.FAILED
        self.status = RunStatus.read(status)
        self.wall_time = wall_time
        #: the run mode that made it ("normal" or "accelerated"; set by Diagram.run)
        self.mode = "normal"
        self.seeds = dict(seeds or {})

    def renamed(self, names: Mapping[str, str]) -> SimulationResult:
        """The same result with signals renamed ``{old: new}`` (a subsystem's inner output
        shown under the subsystem port's outer name); the data is shared, not copied."""
        columns = {names.get(k, k): v for k, v in self._columns.items()}
        units = {names.get(k, k): v for k, v in self.units.items()}
        twin = SimulationResult(
            self.time, self._data, columns, units, step=self.step, status=self.status,
            wall_time=self.wall_time, seeds=self.seeds,
        )  # fmt: skip
        twin.mode = self.mode
        return twin

    @property
    def complete(self) -> bool:
        """True when the run reached its end time (:attr:`status` is ``ok``)."""
        return self.status is RunStatus.OK

    @property
    def signals(self) -> list[str]:
        """Names ``"block.port"`` of the recorded signals, in diagram order."""
        return list(self._columns)

    def keys(self) -> list[str]:
        """Same as :attr:`signals`."""
        return self.signals

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in self._columns

    def __len__(self) -> int:
        return len(self.time)

    def width(self, name: str) -> int:
        """Number of elements of the signal ``name``."""
        lo, hi = self._lookup(name)
        return hi - lo

    def _lookup(self, name: str) -> tuple[int, int]:
        try:
            return self._columns[name]
        except KeyError:
            listed = ", ".join(self._columns) or "none"
            raise KeyError(f"no recorded signal {name!r}; recorded: {listed}") from None

    def __getitem__(self, name: str) -> np.ndarray:
        base, index = split_element(name) if name not in self._columns else (name, None)
        if index is not None:
            lo, hi = self._lookup(base)
            return self._data[:, lo + element_offset(name, hi - lo)]
        lo, hi = self._lookup(name)
        return self._data[:, lo] if hi - lo == 1 else self._data[:, lo:hi]

    def non_finite(self) -> dict[str, float]:
        """``{signal: first time (s)}`` of every recorded signal that holds a NaN or an Inf
        (a signal no block reads does not stop a run, so it is reported here)."""
        found: dict[str, float] = {}
        if not len(self.time):
            return found
        bad_rows = ~np.isfinite(self._data)
        if not bad_rows.any():
            return found
        for name, (lo, hi) in self._columns.items():
            rows = np.flatnonzero(bad_rows[:, lo:hi].any(axis=1))
            if rows.size:
                found[name] = float(self.time[rows[0]])
        return found

    def column_names(self, signals: Iterable[str] | None = None) -> list[str]:
        """CSV column names: ``block.port`` for width 1, ``block.port[i]`` (1-based) else."""
        names = []
        for s in self.signals if signals is None else signals:
            w = self.width(s)
            names += [s] if w == 1 else [f"{s}[{i}]" for i in range(1, w + 1)]
        return names

    def to_csv(self, path: str | Path, signals: Sequence[str] | None = None) -> Path:
        """Write ``time`` and the signals (all by default) to a CSV file; return its path.

        Both files are written to a temporary name beside them and renamed, so a failed
        write leaves the previous files as they were. Values are written with 17 significant
        digits, so reading the file back gives the
        same floats. Every header carries its unit, ``time [s]``, ``arm.q[1] [rad]``
        (:meth:`from_csv` and ``FromFile`` read both forms). Beside it,
        :func:`sidecar_path` (``run.csv`` -> ``run.json``) records what the numbers do not
        say: every column's unit, the step (s), the run's :attr:`status`, and the seeds
        of the random blocks (:attr:`seeds`).
        """
        chosen = self.signals if signals is None else list(signals)
        blocks = [self.time[:, None]]
        for s in chosen:
            lo, hi = self._lookup(s)
            blocks.append(self._data[:, lo:hi])
        table = np.hstack(blocks)
        path = Path(path)
        with atomic_path(path) as tmp, tmp.open("w", newline="") as f:
            writer = csv.writer(f)
            header = ["time [s]"]
            for sig in chosen:
                header += [
                    column_header(c, self.units.get(sig, "1")) for c in self.column_names([sig])
                ]
            writer.writerow(header)
            for row in table:
                writer.writerow([repr(float(v)) for v in row])
        units = {"time": "s"}
        for s in chosen:
            units.update({c: self.units.get(s, "1") for c in self.column_names([s])})
        meta = {
            "csv": path.name, "step_s": self.step, "samples": len(self.time),
            "status": self.status.value, "units": units, "seeds": self.seeds,
        }  # fmt: skip
        atomic_write_text(sidecar_path(path), json.dumps(meta, indent=2) + "\n")
        return path

    @classmethod
    def from_csv(cls, path: str | Path) -> SimulationResult:
        """Read a CSV written by :meth:`to_csv` (headers with or without units) back into a
        result: the same signals, units, times and values (17 digits: the same floats), and
        the seeds, step and status from the JSON sidecar where there is one (an old sidecar's
        ``"complete"`` read as the status: :meth:`RunStatus.from_record`)."""
        from nnpid_cosim.signal_table import read_signal_table

        table = read_signal_table(path)
        if not table.names or table.names[0] != "time":
            raise ValueError(f"{path}: the first column must be the time, got {table.names[:1]}")
        columns: dict[str, tuple[int, int]] = {}
        units: dict[str, str] = {}
        for i, name in enumerate(table.names[1:]):
            base = element_base(name)
            lo, _ = columns.get(base, (i, i))
            columns[base] = (lo, i + 1)
            units[base] = table.units[name]
        sidecar = sidecar_path(path)
        meta = json.loads(sidecar.read_text(encoding="utf-8")) if sidecar.is_file() else {}
        time = table.data[:, 0]
        step = meta.get("step_s", float(time[1] - time[0]) if len(time) > 1 else float("nan"))
        return cls(time, table.data[:, 1:], columns, units, step=step,
                   status=RunStatus.from_record(meta), seeds=meta.get("seeds", {}))  # fmt: skip

    def to_pandas(self, signals: Sequence[str] | None = None) -> Any:
        """The signals as a ``pandas.DataFrame`` indexed by time (s), one column per element.

        Columns are named as in the CSV (``block.port``, ``block.port[i]``), values in the
        signals' own (SI) units; ``frame.attrs["units"]`` maps every column to its unit and
        ``frame.attrs["step"]`` is h (s). pandas is optional: without it this raises an
        ImportError that says how to install it.
        """
        try:
            import pandas as pd
        except ImportError:
            raise ImportError(
                "SimulationResult.to_pandas() needs pandas, which nnpid-cosim does not "
                "install: pip install pandas (or use to_csv(), or result[name] arrays)"
            ) from None
        chosen = self.signals if signals is None else list(signals)
        blocks, units = [], {}
        for s in chosen:
            lo, hi = self._lookup(s)
            blocks.append(self._data[:, lo:hi])
            for column in self.column_names([s]):
                units[column] = self.units.get(s, "1")
        data = np.hstack(blocks) if blocks else np.empty((len(self.time), 0))
        frame = pd.DataFrame(
            data, index=pd.Index(np.asarray(self.time), name="time"),
            columns=self.column_names(chosen),
        )  # fmt: skip
        frame.attrs["units"] = units
        frame.attrs["step"] = self.step
        return frame

    def plot(
        self, signals: Sequence[str] | None = None, *, title: str | None = None,
        unit: str | None = None,
    ) -> Any:  # fmt: skip
        """Plot the signals against time, one panel per signal; return the figure.

        Vector signals get one line per element, labelled ``[1]``, ``[2]``, ... .
        ``unit`` (``"deg"``, ``"rpm"``, ``"ms"``, ...) shows the signals in that unit where
        the unit checker knows the factor from theirs (:func:`converted`: rad to deg,
        rad/s to deg/s or rpm, ...); a signal in another unit is refused by name.
        """
        import matplotlib.pyplot as plt

        chosen = self.signals if signals is None else list(signals)
        if not chosen:
            raise ValueError("nothing to plot: the result has no signals")
        shown = {name: self.converted(name, unit) for name in chosen}
        fig, axes = plt.subplots(len(chosen), 1, sharex=True, squeeze=False)
        fig.set_size_inches(8.0, 1.0 + 1.8 * len(chosen))
        for ax, name in zip(axes[:, 0], chosen, strict=True):
            values, shown_unit = shown[name]
            if values.ndim == 1:
                ax.plot(self.time, values, drawstyle="steps-post")
            else:
                for i in range(values.shape[1]):
                    ax.plot(self.time, values[:, i], drawstyle="steps-post", label=f"[{i + 1}]")
                ax.legend(loc="best", fontsize="small", ncol=min(4, values.shape[1]))
            ax.set_ylabel(f"{name}\n[{shown_unit}]")
            ax.grid(True, alpha=0.3)
        axes[-1, 0].set_xlabel("time [s]")
        if title:
            fig.suptitle(title)
        fig.tight_layout()
        return fig

    def converted(self, name: str, unit: str | None) -> tuple[np.ndarray, str]:
        """``(values, unit)`` of signal ``name`` in ``unit`` (None: its own unit).

        Raises
        ------
        ValueError
            When no factor from the signal's unit to ``unit`` is known (names both).
        """
        values, own = self[name], self.units.get(name, "1")
        if unit is None:
            return values, own
        from .units import conversion_factor, same_unit

        if same_unit(own, unit):
            return values, unit
        factor = conversion_factor(own, unit)
        if factor is None:
            raise ValueError(
                f"cannot show {name!r} in {unit!r}: it is in {own!r}, and no factor from "
                f"{own!r} to {unit!r} is known (nnpid_cosim.diagram.units.UNIT_CONVERSIONS)"
            )
        return values * factor, unit

    def _repr_html_(self) -> str:
        """A table for notebooks: the time span, the step, every signal with its width and
        unit, and the seeds of the random blocks."""
        esc = html.escape
        span = f"t = {self.time[0]:g} .. {self.time[-1]:g} s" if len(self.time) else "no samples"
        rows = "".join(
            f"<tr><td>{esc(s)}</td><td>{self.width(s)}</td><td>{esc(self.units.get(s, '1'))}</td>"
            "</tr>"
            for s in self.signals
        )
        seeds = ", ".join(f"{esc(b)}: {v}" for b, v in self.seeds.items()) or "none"
        state = "" if self.complete else " (partial: the run failed)"
        return (
            f"<p><b>SimulationResult</b>{state}: {len(self.time)} samples, {span}, "
            f"h = {self.step:g} s; seeds: {seeds}</p><table><thead><tr><th>signal</th>"
            f"<th>width</th><th>unit</th></tr></thead><tbody>{rows}</tbody></table>"
        )

    def __repr__(self) -> str:
        state = "" if self.complete else ", partial"
        return (
            f"SimulationResult({len(self.time)} samples, h = {self.step:g} s, "
            f"{len(self._columns)} signals{state})"
        )
