"""Tables of sampled signals in files: the CSV a result writes, and CSV or Parquet files a
``FromFile`` block reads.

A CSV column header is a name with an optional unit in brackets, ``arm.q[1] [rad]`` (what
``SimulationResult.to_csv`` writes) or a bare name ``arm.q[1]``; a bare header takes its
unit from the result's JSON sidecar when there is one (``run.csv`` -> ``run.json``), else
``"1"``. A Parquet file (read with pandas, which needs pyarrow) gives its column names; its
units are ``"1"`` unless given.
"""

from __future__ import annotations

import csv
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["SignalTable", "column_header", "read_signal_table", "split_header"]

_HEADER = re.compile(r"^(.*?\S)\s+\[([^\[\]]*)\]$")


def column_header(name: str, unit: str) -> str:
    """The CSV header of a column: ``"arm.q[1] [rad]"``."""
    return f"{name} [{unit or '1'}]"


def split_header(cell: str) -> tuple[str, str | None]:
    """``"arm.q[1] [rad]"`` -> ``("arm.q[1]", "rad")``; ``"arm.q[1]"`` -> ``("arm.q[1]", None)``.

    A trailing ``[...]`` is a unit only after a space: ``arm.q[1]`` is an element index.
    """
    cell = cell.strip()
    m = _HEADER.match(cell)
    return (m.group(1), m.group(2)) if m else (cell, None)


@dataclass(frozen=True)
class SignalTable:
    """Columns of a file: ``names`` (headers without units), ``units`` (name -> unit) and
    ``data`` (one row per sample, one column per name)."""

    names: list[str]
    units: dict[str, str]
    data: np.ndarray

    def column(self, name: str) -> np.ndarray:
        """The values of column ``name``; KeyError listing the columns."""
        try:
            return self.data[:, self.names.index(name)]
        except ValueError:
            raise KeyError(
                f"no column {name!r}; columns: {', '.join(self.names) or 'none'}"
            ) from None


def _read_csv(path: Path) -> SignalTable:
    with path.open(newline="", encoding="utf-8") as f:
        header = next(csv.reader(f), None)
    if not header:
        raise ValueError(f"{path}: empty file (expected a header row of column names)")
    names, units = [], {}
    for cell in header:
        name, unit = split_header(cell)
        names.append(name)
        if unit is not None:
            units[name] = unit
    sidecar = path.with_name(path.stem + ".json")
    if len(units) < len(names) and sidecar.is_file():
        try:
            known = json.loads(sidecar.read_text(encoding="utf-8")).get("units", {})
        except (ValueError, AttributeError):
            known = {}
        units.update({n: str(known[n]) for n in names if n not in units and n in known})
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise ValueError(f"{path}: not a table of numbers below the header: {exc}") from None
    if data.shape[1] != len(names):
        raise ValueError(f"{path}: {len(names)} column names but {data.shape[1]} values a row")
    return SignalTable(names, {n: units.get(n, "1") for n in names}, data)


def _read_parquet(path: Path) -> SignalTable:
    try:
        import pandas as pd

        frame = pd.read_parquet(path)
    except ImportError as exc:
        raise ImportError(
            f"{path}: reading Parquet needs pandas and pyarrow (pip install pandas pyarrow), "
            f"or write the table as CSV ({exc})"
        ) from None
    names = [str(c) for c in frame.columns]
    data = frame.to_numpy(dtype=float)
    return SignalTable(names, dict.fromkeys(names, "1"), data.reshape(len(frame), len(names)))


def read_signal_table(path: str | Path) -> SignalTable:
    """Read a CSV (``.csv``) or Parquet (``.parquet``, ``.pq``) table of signals.

    Raises
    ------
    ValueError
        For another suffix, an empty file or a value that is not a number.
    OSError
        When the file cannot be read.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return _read_csv(path)
    if suffix in (".parquet", ".pq"):
        return _read_parquet(path)
    raise ValueError(f"{path}: a signal table is a .csv or .parquet file, got {suffix or 'none'!r}")
