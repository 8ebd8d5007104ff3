"""Reading ``metrics.csv``: its columns and its rows as typed values.

The metrics table of docs/architecture.md section 7 has one row per scenario x controller x
plant x joint x seed with the columns :data:`COLUMNS` (the run's keys, the metrics of the
registry, the divergence flag). :func:`load_metrics` reads it (a path or rows) and checks
every value, naming the row of a bad one. :mod:`nnpid_cosim.analysis.tables` builds the
tables from the rows and re-exports these names.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Iterable, Mapping

import numpy as np

from .registry import METRICS, METRICS_CSV_COLUMNS

__all__ = ["COLUMNS", "METRIC_COLUMNS", "load_metrics"]

#: The columns of ``metrics.csv`` (docs/architecture.md section 7), in order: the run's keys, the
#: metrics of :data:`~nnpid_cosim.analysis.registry.METRICS_CSV_COLUMNS`, the divergence flag.
COLUMNS: tuple[str, ...] = (
    ("scenario", "controller", "plant", "joint", "seed") + METRICS_CSV_COLUMNS + ("diverged",)
)

#: The numeric metric columns, with a short heading and a number format each (from the
#: metric registry, :data:`~nnpid_cosim.analysis.registry.METRICS`).
METRIC_COLUMNS: dict[str, tuple[str, str]] = {m.name: (m.heading, m.fmt) for m in METRICS.values()}

_INTS = ("joint", "seed")
_STRINGS = ("scenario", "controller", "plant")


def _parse_bool(value: object) -> bool:
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | float):
        return bool(value)
    text = str(value).strip().lower()
    if text in ("true", "1", "yes"):
        return True
    if text in ("false", "0", "no", ""):
        return False
    raise ValueError(f"diverged must be a boolean, got {value!r}")


def _normalise_row(row: Mapping[str, object], index: int) -> dict[str, object]:
    # the tracking columns came later: a table without them reads as NaN there
    optional = {name for name, m in METRICS.items() if m.value is None}
    missing = [c for c in COLUMNS if c not in row and c not in optional]
    if missing:
        raise ValueError(f"metrics row {index} lacks the column(s) {', '.join(missing)}")
    out: dict[str, object] = {}
    for name in _STRINGS:
        out[name] = str(row[name])
    for name in _INTS:
        try:
            out[name] = int(row[name])  # type: ignore[call-overload]
        except (TypeError, ValueError) as exc:
            raise ValueError(f"metrics row {index}: {name} must be an integer") from exc
    for name in METRIC_COLUMNS:
        raw = row.get(name)
        try:
            out[name] = float("nan") if raw in ("", None) else float(raw)  # type: ignore[arg-type]
        except (TypeError, ValueError) as exc:
            raise ValueError(f"metrics row {index}: {name} must be a number, got {raw!r}") from exc
    out["diverged"] = _parse_bool(row["diverged"])
    return out


def load_metrics(
    source: str | os.PathLike[str] | Iterable[Mapping[str, object]],
) -> list[dict[str, object]]:
    """Read a metrics table into a list of typed rows.

    Parameters
    ----------
    source : path or iterable of mappings
        A ``metrics.csv`` path or rows with (at least) the columns :data:`COLUMNS`.

    Returns
    -------
    list of dict
        ``scenario``, ``controller``, ``plant`` as str; ``joint``, ``seed`` as int; the
        metrics as float (empty cells become NaN); ``diverged`` as bool.

    Raises
    ------
    ValueError
        A missing column or a value of the wrong type (the message names the row).
    """
    if isinstance(source, str | os.PathLike):
        with open(source, newline="", encoding="utf-8") as fh:
            rows: Iterable[Mapping[str, object]] = list(csv.DictReader(fh))
    else:
        rows = source
    return [_normalise_row(row, i) for i, row in enumerate(rows)]
