"""The results store of a sweep folder: Parquet part files of finished runs and failures,
written atomically, read back for resume and the summary (:class:`ResultStore`).
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from nnpid_cosim.experiments.sweep.expand import RunConfig
from nnpid_cosim.experiments.sweep.variables import (
    _METRICS,
    VARIABLES,
    SweepError,
    SweepSpec,
    _jsonable,
    _owner,
)
from nnpid_cosim.experiments.sweep.worker import RunResult

__all__ = [
    "ResultStore",
    "warm_pyarrow",
]


def _pyarrow() -> tuple[Any, Any]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:  # pragma: no cover - pyarrow is a dependency of the sweep
        raise SweepError("the sweep's results store needs pyarrow: pip install pyarrow") from None
    return pa, pq


def warm_pyarrow() -> None:
    """Import pyarrow and what its first array imports (pandas, when it is installed:
    pyarrow checks each input against pandas' types, about half a second), so that the
    first :meth:`ResultStore.flush` does not pay for it; a campaign calls it while its
    workers start."""
    pa, _ = _pyarrow()
    pa.array([0.0], type=pa.float64())


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


class ResultStore:
    """Parquet part files in ``DIR/results`` (finished runs) and ``DIR/failures``.

    Rows are buffered and written by :meth:`flush` as one part file per call: written to a
    temporary name, fsynced, then renamed, so a part file is either complete or absent.

    Parameters
    ----------
    root : path-like
        The sweep's output folder.
    setting_columns : sequence of str
        Columns of the swept controller settings (``"<controller>.<name>"``).
    numeric : mapping of str to bool
        Per setting column: stored as float64 (True) or as JSON text (False).
    """

    def __init__(
        self,
        root: str | os.PathLike,
        setting_columns: Sequence[str] = (),
        numeric: Mapping[str, bool] | None = None,
    ) -> None:
        self.root = Path(root)
        self.results_dir = self.root / "results"
        self.failures_dir = self.root / "failures"
        self.setting_columns = tuple(setting_columns)
        self.numeric = dict(numeric or {})
        self._rows: list[dict[str, Any]] = []
        self._failures: list[dict[str, Any]] = []
        self._counter = 0
        for folder in (self.results_dir, self.failures_dir):
            folder.mkdir(parents=True, exist_ok=True)

    def recover(self) -> list[Path]:
        """Clean up after a crash (only while holding the folder, as :func:`run_sweep` does).

        Deletes temporary files of writes that never finished and renames part files that
        cannot be read (e.g. after a disk error) to ``*.parquet.unreadable``, so that their
        runs count as not done and are run again. Returns the files set aside.
        """
        _, pq = _pyarrow()
        set_aside = []
        for folder in (self.results_dir, self.failures_dir):
            for leftover in folder.glob("*.tmp"):
                leftover.unlink()
            for part in self._parts(folder):
                try:
                    pq.read_schema(part)
                except Exception:  # noqa: BLE001 - any unreadable file is set aside
                    bad = part.with_suffix(".parquet.unreadable")
                    os.replace(part, bad)
                    set_aside.append(bad)
        return set_aside

    def clear(self) -> None:
        """Delete every part file (``reproduce`` without ``--resume`` starts afresh)."""
        for folder in (self.results_dir, self.failures_dir):
            for part in [*self._parts(folder), *folder.glob("*.tmp")]:
                part.unlink()

    # ---- reading --------------------------------------------------------------------------

    @staticmethod
    def _parts(folder: Path) -> list[Path]:
        return sorted(folder.glob("part-*.parquet"))

    def _read_parts(self, folder: Path, columns: Sequence[str] | None = None) -> list[Any]:
        pa, pq = _pyarrow()
        tables = []
        for part in self._parts(folder):
            try:
                tables.append(pq.read_table(part, columns=columns))
            except (OSError, pa.ArrowInvalid) as exc:  # its runs count as not done
                print(f"sweep: skipped the unreadable {part}: {exc}", file=sys.stderr)
        return tables

    def has_data(self) -> bool:
        """True when the folder holds results or failures of an earlier session."""
        return bool(self._parts(self.results_dir) or self._parts(self.failures_dir))

    def done_ids(self) -> set[str]:
        """Run ids with their rows in ``results/``."""
        done: set[str] = set()
        for table in self._read_parts(self.results_dir, columns=["run_id"]):
            done.update(table.column("run_id").to_pylist())
        return done

    def code_versions(self) -> set[str]:
        """The :func:`code_version` values of the stored results."""
        versions: set[str] = set()
        for part in self._parts(self.results_dir):
            _, pq = _pyarrow()
            if "code_version" in pq.read_schema(part).names:
                versions.update(
                    pq.read_table(part, columns=["code_version"])["code_version"]
                    .unique()
                    .to_pylist()
                )
        return versions

    def modes(self) -> set[str]:
        """The run modes (``"normal"``, ``"accelerated"``) of the stored results; results
        written before the store had a ``mode`` column count as ``"normal"``."""
        modes: set[str] = set()
        for part in self._parts(self.results_dir):
            _, pq = _pyarrow()
            if "mode" in pq.read_schema(part).names:
                column = pq.read_table(part, columns=["mode"])["mode"]
                modes.update(m or "normal" for m in column.unique().to_pylist())
            else:
                modes.add("normal")
        return modes

    def read_results(self) -> Any:
        """Every stored result row as one ``pyarrow.Table`` (None when there is none).

        A run stored twice (run again on resume because its trace was missing) keeps the
        rows of its latest part file only.
        """
        import pyarrow.compute as pc

        tables = self._read_parts(self.results_dir)
        seen: set[str] = set()
        latest = []
        for table in reversed(tables):
            ids = table.column("run_id")
            if seen:
                table = table.filter(pc.invert(pc.is_in(ids, value_set=_pyarrow()[0].array(
                    sorted(seen), type=ids.type))))  # fmt: skip
            seen.update(table.column("run_id").to_pylist())
            latest.append(table)
        return self._concat(latest[::-1])

    def rows_of(self, run_ids: Sequence[str]) -> list[dict[str, Any]]:
        """The stored rows of the given runs, in the order of ``run_ids`` then joint."""
        table = self.read_results()
        if table is None or not run_ids:
            return []
        by_id: dict[str, list[dict[str, Any]]] = {}
        for row in table.to_pylist():
            by_id.setdefault(row["run_id"], []).append(row)
        return [row for i in run_ids for row in sorted(by_id.get(i, []), key=lambda r: r["joint"])]

    def read_failures(self) -> Any:
        """Every recorded failed attempt as one ``pyarrow.Table`` (None when there is none)."""
        return self._concat(self._read_parts(self.failures_dir))

    @staticmethod
    def _concat(tables: list[Any]) -> Any:
        if not tables:
            return None
        pa, _ = _pyarrow()
        return pa.concat_tables(tables, promote_options="default")

    # ---- writing --------------------------------------------------------------------------

    def _config_row(self, config: RunConfig) -> dict[str, Any]:
        options = dict(config.controller_options)
        row: dict[str, Any] = {
            "run_id": config.run_id,
            "controller": config.controller,
            "scenario": config.scenario,
            "plant": config.plant,
            "t_end": config.t_end,
            "seed": config.seed,
            "sample": config.sample,
            "payload": config.payload,
            "disturbance_amplitude": config.disturbance_amplitude,
            "disturbance_start": config.disturbance_start,
            "disturbance_duration": config.disturbance_duration,
            "noise_sigma_deg": config.noise_sigma_deg,
            "mode": config.mode,
            "controller_options": json.dumps(_jsonable(options), sort_keys=True),
            "faults": json.dumps(_jsonable(dict(config.faults)), sort_keys=True)
            if config.faults
            else None,
        }
        for column in self.setting_columns:
            ctrl, name = column.split(".", 1)
            value = options.get(name) if ctrl == config.controller else None
            if value is not None and not self.numeric.get(column, False):
                value = json.dumps(_jsonable(value))
            elif value is not None:
                value = float(value)
            row[column] = value
        return row

    def add(self, result: RunResult) -> None:
        """Buffer a finished run (or a failure) for the next :meth:`flush`."""
        base = self._config_row(result.config)
        base["mode"] = result.mode or base["mode"]  # what "auto" resolved to, when it ran
        common = {
            "status": result.status,
            "error": result.error,
            "wall_time_s": float(result.wall_time_s),
            "worker": result.worker,
            "code_version": result.code_version,
            "config_json": result.config.config_json(),
        }
        if result.status == "failed":
            self._failures.append(
                {
                    **base,
                    **common,
                    "traceback": result.traceback,
                    "detail": result.detail,
                    "finished_at": time.time(),
                }
            )
            return
        for row in result.rows:
            self._rows.append({**base, **row, **common})

    @property
    def pending(self) -> int:
        """Buffered rows not written yet."""
        return len(self._rows) + len(self._failures)

    def _schema(self, failures: bool) -> Any:
        pa, _ = _pyarrow()
        fields = [
            ("run_id", pa.string()),
            ("controller", pa.string()),
            ("scenario", pa.string()),
            ("plant", pa.string()),
            ("t_end", pa.float64()),
            ("seed", pa.int64()),
            ("sample", pa.int64()),
        ]
        fields += [(v, pa.float64()) for v in VARIABLES]
        fields += [("mode", pa.string())]
        fields += [("controller_options", pa.string()), ("faults", pa.string())]
        fields += [
            (c, pa.float64() if self.numeric.get(c) else pa.string()) for c in self.setting_columns
        ]
        if not failures:
            fields += [("joint", pa.int64())] + [(m, pa.float64()) for m in _METRICS]
            fields += [("diverged", pa.bool_())]
        fields += [
            ("status", pa.string()),
            ("error", pa.string()),
            ("wall_time_s", pa.float64()),
            ("worker", pa.string()),
            ("code_version", pa.string()),
            ("config_json", pa.string()),
        ]
        if failures:
            fields += [
                ("traceback", pa.string()),
                ("detail", pa.string()),
                ("finished_at", pa.float64()),
            ]
        return pa.schema(fields)

    def _write(self, folder: Path, rows: list[dict[str, Any]], failures: bool) -> None:
        pa, pq = _pyarrow()
        table = pa.Table.from_pylist(rows, schema=self._schema(failures))
        self._counter += 1
        name = f"part-{time.time_ns():020d}-{os.getpid()}-{self._counter:06d}.parquet"
        tmp = folder / (name + ".tmp")
        with open(tmp, "wb") as handle:
            pq.write_table(table, handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, folder / name)
        _fsync_dir(folder)

    def flush(self) -> None:
        """Write the buffered rows as new part files (nothing when the buffer is empty)."""
        if self._rows:
            self._write(self.results_dir, self._rows, failures=False)
            self._rows = []
        if self._failures:
            self._write(self.failures_dir, self._failures, failures=True)
            self._failures = []


def _store_for(root: Path, spec: SweepSpec) -> ResultStore:
    settings = [v for v in spec.swept if _owner(v) is not None]
    return ResultStore(root, settings, {v: spec.is_numeric(v) for v in settings})
