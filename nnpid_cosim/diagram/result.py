"""The sampled signals of a run (:class:`SimulationResult`)."""

from __future__ import annotations

import csv
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["SimulationResult"]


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
    complete : bool
        False for the partial result attached to a :class:`SimulationError`.
    wall_time : float
        Wall-clock duration of the run (s).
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
    ) -> None:
        self.time = time
        self._data = data
        self._columns = dict(columns)
        self.units = dict(units)
        self.step = step
        self.complete = complete
        self.wall_time = wall_time
        #: the run mode that made it ("normal" or "accelerated"; set by Diagram.run)
        self.mode = "normal"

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
        match = re.fullmatch(r"(.+)\[(\d+)\]", name) if name not in self._columns else None
        if match:
            base, index = match.group(1), int(match.group(2))
            lo, hi = self._lookup(base)
            if not 1 <= index <= hi - lo:
                raise KeyError(f"{name!r}: {base} has elements 1..{hi - lo} (1-based)")
            return self._data[:, lo + index - 1]
        lo, hi = self._lookup(name)
        return self._data[:, lo] if hi - lo == 1 else self._data[:, lo:hi]

    def column_names(self, signals: Iterable[str] | None = None) -> list[str]:
        """CSV column names: ``block.port`` for width 1, ``block.port[i]`` (1-based) else."""
        names = []
        for s in self.signals if signals is None else signals:
            w = self.width(s)
            names += [s] if w == 1 else [f"{s}[{i}]" for i in range(1, w + 1)]
        return names

    def to_csv(self, path: str | Path, signals: Sequence[str] | None = None) -> Path:
        """Write ``time`` and the signals (all by default) to a CSV file; return its path.

        Values are written with 17 significant digits, so reading the file back gives the
        same floats.
        """
        chosen = self.signals if signals is None else list(signals)
        blocks = [self.time[:, None]]
        for s in chosen:
            lo, hi = self._lookup(s)
            blocks.append(self._data[:, lo:hi])
        table = np.hstack(blocks)
        path = Path(path)
        with path.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(["time", *self.column_names(chosen)])
            for row in table:
                writer.writerow([repr(float(v)) for v in row])
        return path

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

    def plot(self, signals: Sequence[str] | None = None, *, title: str | None = None) -> Any:
        """Plot the signals against time, one panel per signal; return the figure.

        Vector signals get one line per element, labelled ``[1]``, ``[2]``, ... .
        """
        import matplotlib.pyplot as plt

        chosen = self.signals if signals is None else list(signals)
        if not chosen:
            raise ValueError("nothing to plot: the result has no signals")
        fig, axes = plt.subplots(len(chosen), 1, sharex=True, squeeze=False)
        fig.set_size_inches(8.0, 1.0 + 1.8 * len(chosen))
        for ax, name in zip(axes[:, 0], chosen, strict=True):
            values = self[name]
            if values.ndim == 1:
                ax.plot(self.time, values, drawstyle="steps-post")
            else:
                for i in range(values.shape[1]):
                    ax.plot(self.time, values[:, i], drawstyle="steps-post", label=f"[{i + 1}]")
                ax.legend(loc="best", fontsize="small", ncol=min(4, values.shape[1]))
            ax.set_ylabel(f"{name}\n[{self.units.get(name, '1')}]")
            ax.grid(True, alpha=0.3)
        axes[-1, 0].set_xlabel("time [s]")
        if title:
            fig.suptitle(title)
        fig.tight_layout()
        return fig

    def __repr__(self) -> str:
        state = "" if self.complete else ", partial"
        return (
            f"SimulationResult({len(self.time)} samples, h = {self.step:g} s, "
            f"{len(self._columns)} signals{state})"
        )
