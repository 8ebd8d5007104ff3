"""The campaign's CSV views of its results: ``metrics.csv`` and ``failures.json``.

:class:`CsvViews` appends every finished run's rows to ``metrics.csv`` (fsynced: a campaign
that stops keeps them), then writes the file again, atomically, with the rows in the order of
the campaign's configurations, so that the same campaign gives the same bytes however its
workers were scheduled.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from nnpid_cosim.analysis.atomic import atomic_path, atomic_write_text
from nnpid_cosim.experiments.sweep.worker import RunResult

__all__ = ["CsvViews"]


class CsvViews:
    """``metrics.csv`` and ``failures.json``.

    The rows are appended and fsynced as runs finish (a campaign that stops keeps them), in
    the order the runs finished in; :meth:`close` writes the file again, atomically, with the
    rows in the order of the campaign's configurations, so that the same campaign gives the
    same bytes however its workers were scheduled.
    """

    #: the run's keys of a metrics.csv row, taken from its configuration
    KEYS = ("scenario", "controller", "plant", "seed")

    def __init__(
        self, root: Path, kept: Sequence[Mapping[str, Any]], order: Mapping[str, int]
    ) -> None:
        from nnpid_cosim.analysis.tables import COLUMNS

        self.columns = list(COLUMNS)
        self.root = root
        self.order = order
        self.written: list[tuple[int, int, dict[str, Any]]] = []  # (config, arrival, row)
        self.handle = (root / "metrics.csv").open("w", newline="")
        self.writer = csv.DictWriter(self.handle, fieldnames=self.columns)
        self.writer.writeheader()
        for row in kept:
            self._write([row], row.get("run_id"))

    @staticmethod
    def _text(value: Any) -> Any:
        if isinstance(value, float):
            return "nan" if math.isnan(value) else f"{value:.6g}"
        return value

    def _write(self, rows: Sequence[Mapping[str, Any]], run_id: Any) -> None:
        position = self.order.get(run_id, len(self.order))
        for row in rows:
            text = {k: self._text(row.get(k, float("nan"))) for k in self.columns}
            self.writer.writerow(text)
            self.written.append((position, len(self.written), text))
        self.handle.flush()
        os.fsync(self.handle.fileno())

    def add(self, result: RunResult) -> None:
        if result.status == "failed":
            return
        keys = {k: getattr(result.config, k) for k in self.KEYS}
        self._write([{**keys, **row} for row in result.rows], result.config.run_id)

    def close(self, results: Sequence[RunResult]) -> None:
        self.handle.close()
        with (
            atomic_path(self.root / "metrics.csv") as tmp,
            tmp.open("w", newline="", encoding="utf-8") as fh,
        ):
            writer = csv.DictWriter(fh, fieldnames=self.columns)
            writer.writeheader()
            writer.writerows(row for _, _, row in sorted(self.written, key=lambda w: w[:2]))
        failed = []
        for r in results:
            if r.status != "failed":
                continue
            record = {k: getattr(r.config, k) for k in self.KEYS}
            record.update(run_id=r.config.run_id, error=r.error, traceback=r.traceback or r.error)
            if r.detail:
                record["detail"] = json.loads(r.detail)
            failed.append(record)
        path = self.root / "failures.json"
        if failed:
            atomic_write_text(path, json.dumps(failed, indent=2))
        else:
            path.unlink(missing_ok=True)
