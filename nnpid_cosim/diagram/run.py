"""The fixed-step run loop of the co-simulation master and its error handling.

The hot loop (:meth:`_Run._loop`) is kept whole, in one place, on purpose: it is what every
sample of every run pays for.
"""

from __future__ import annotations

import math
import time as _time
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..run_status import RunStatus
from ..seeds import block_seed
from .compile import _Entry, _Plan
from .errors import (
    DivergenceError,
    NonFiniteOutputWarning,
    NonFiniteSignalError,
    SimulationError,
    _time_str,
    run_status_of,
)
from .result import SimulationResult

__all__: list[str] = []


class _Run:
    """One execution of a compiled plan (the run loop and its error handling)."""

    def __init__(
        self, plan: _Plan, t0: float, h: float, n: int, record: Sequence[str] | None
    ) -> None:
        self.plan = plan
        self.t0 = t0
        self.h = h
        self.n = n
        self.record = record
        self.data = np.full((n + 1, plan.n_signals), np.nan)
        self.rows_done = 0  # rows 0..rows_done-1 are complete
        # logged signals asked for by ``record``: [(entry, [(signal, lo, hi)])] into logdata
        chosen = [s for s in (record or ()) if s in plan.log_ports]
        self.log_columns: dict[str, tuple[int, int]] = {}
        by_entry: dict[str, tuple[_Entry, Any, list[tuple[str, int, int]]]] = {}
        pos = 0
        for s in chosen:
            e, signal, port = plan.log_ports[s]
            self.log_columns[s] = (pos, pos + port.width)
            slot = (signal, pos, pos + port.width)
            by_entry.setdefault(e.name, (e, plan.log_fns[e.name], []))[2].append(slot)
            pos += port.width
        self.logging = list(by_entry.values())
        self.logdata = np.full((n + 1, pos), np.nan)

    def result(
        self, complete: bool, wall: float, status: RunStatus | None = None
    ) -> SimulationResult:
        k = self.rows_done
        time = self.t0 + np.arange(k) * self.h
        plan = self.plan
        names = list(plan.columns) if self.record is None else list(self.record)
        if names == list(plan.columns):
            data, columns = self.data[:k], dict(plan.columns)
        else:
            idx, columns, pos = [], {}, 0
            both = np.hstack([self.data[:k], self.logdata[:k]]) if self.logging else self.data
            for s in names:
                if s in self.log_columns:
                    lo, hi = (plan.n_signals + c for c in self.log_columns[s])
                else:
                    lo, hi = plan.columns[s]
                idx += range(lo, hi)
                columns[s] = (pos, pos + hi - lo)
                pos += hi - lo
            data = both[:k, idx]
        units = {
            s: plan.units[s] if s in plan.units else plan.log_ports[s][2].unit or "1"
            for s in columns
        }
        seeds = {e.name: seed for e in plan.entries if (seed := block_seed(e.block)) is not None}
        return SimulationResult(
            time, data, columns, units, step=self.h, complete=complete, wall_time=wall,
            seeds=seeds, status=status,
        )  # fmt: skip

    def execute(self) -> SimulationResult:
        start = _time.perf_counter()
        initialized: list[_Entry] = []
        failure: BaseException | None = None
        try:
            for e in self.plan.entries:
                initialized.append(e)
                try:
                    e.block.initialize(self.t0)
                except Exception as exc:
                    raise self._wrap(exc, e, "initialize", self.t0) from exc
            self._loop()
        except BaseException as exc:
            failure = exc
            raise
        finally:
            self._terminate(initialized, failure, _time.perf_counter() - start)
        result = self.result(True, _time.perf_counter() - start)
        bad = result.non_finite()
        if bad:  # on signals no block reads (a read one stops the run): say so
            warnings.warn(NonFiniteOutputWarning(bad), stacklevel=4)
        return result

    def _terminate(self, entries: list[_Entry], failure: BaseException | None, wall: float):
        if isinstance(failure, SimulationError) and failure.result is None:
            failure.result = self.result(False, wall, run_status_of(failure))
        errors: list[SimulationError] = []
        t_last = self.t0 + max(self.rows_done - 1, 0) * self.h
        for e in entries:
            try:
                e.block.terminate()
            except Exception as exc:  # noqa: BLE001 - every block must get its terminate()
                errors.append(self._wrap(exc, e, "terminate", t_last))
        if not errors:
            return
        if failure is None:
            raise errors[0] from errors[0].__cause__
        if hasattr(failure, "add_note"):  # Python >= 3.11
            for err in errors:
                failure.add_note(f"while cleaning up: {err}")

    def _wrap(
        self, exc: Exception, e: _Entry, phase: str, t: float, port: str | None = None
    ) -> SimulationError:
        if isinstance(exc, SimulationError):
            return exc
        return SimulationError(
            f"block {e.name!r} ({type(e.block).__name__}) failed in {phase}() at "
            f"{_time_str(t)}: {type(exc).__name__}: {exc}",
            block=e.name,
            time=t,
            phase=phase,
            port=port,
        )

    def _validate_outputs(self, e: _Entry, out: Any, t: float) -> None:
        if not isinstance(out, Mapping):
            raise SimulationError(
                f"block {e.name!r} ({type(e.block).__name__}): outputs() must return a dict "
                f"{{port: array}}, got {type(out).__name__} at {_time_str(t)}",
                block=e.name,
                time=t,
                phase="outputs",
            )
        expected = [p for p, _, _ in e.outs]
        missing = [p for p in expected if p not in out]
        extra = [p for p in out if p not in expected]
        if missing or extra:
            raise SimulationError(
                f"block {e.name!r} ({type(e.block).__name__}): outputs() returned ports "
                f"{sorted(out)}, expected {expected} at {_time_str(t)}",
                block=e.name,
                time=t,
                phase="outputs",
            )
        for p, lo, hi in e.outs:
            shape = np.shape(out[p])
            if shape != (hi - lo,) and not (hi - lo == 1 and shape == ()):
                raise SimulationError(
                    f"block {e.name!r} ({type(e.block).__name__}): output port {p!r} has width "
                    f"{hi - lo} but outputs() returned shape {shape} at {_time_str(t)}",
                    block=e.name,
                    time=t,
                    phase="outputs",
                    port=p,
                )

    def _find_non_finite(self, k: int, only: _Entry | None = None) -> None:
        """Raise for the first input (in execution order) that consumes a NaN/Inf at step k."""
        row = self.data[k]
        t = self.t0 + k * self.h
        for e in self.plan.entries if only is None else [only]:
            if e.every != 1 and k % e.every:
                continue  # not on its tick: the block does not read its inputs now
            for p, lo, hi in e.ins:
                value = row[lo:hi]
                if not np.all(np.isfinite(value)):
                    self.rows_done = k + 1
                    raise NonFiniteSignalError(
                        f"non-finite value {value.tolist()} at input '{e.name}.{p}' "
                        f"({type(e.block).__name__}) at {_time_str(t)}, coming from "
                        f"'{e.sources[p]}'; the run was stopped (partial result in .result)",
                        block=e.name,
                        port=p,
                        time=t,
                        phase="outputs" if e.feedthrough else "step",
                        source=e.sources[p],
                        value=value.copy(),
                    )

    @staticmethod
    def _divergence(e: _Entry, t: float, message: Any) -> DivergenceError:
        """The error for a check of ``e`` that reported ``message`` at ``t``."""
        return DivergenceError(
            f"block {e.name!r} ({type(e.block).__name__}) diverged at {_time_str(t)}: "
            f"{message}; the run was stopped (partial result in .result)",
            block=e.name,
            time=t,
            phase="step",
            check=str(message),
        )

    def _log(self, k: int, t: float) -> None:
        """Store the logged signals asked for at sample ``k`` (held between ticks)."""
        row = self.logdata[k]
        for e, log, slots in self.logging:
            if e.every != 1 and k % e.every:
                for _, lo, hi in slots:
                    row[lo:hi] = self.logdata[k - 1, lo:hi]
                continue
            try:
                values = log(t)
                for s, lo, hi in slots:
                    row[lo:hi] = values[s]
            except Exception as exc:
                raise self._wrap(exc, e, "log", t) from exc

    def _loop(self) -> None:  # noqa: C901 - the hot loop is kept in one place on purpose
        plan, data, t0, h, n = self.plan, self.data, self.t0, self.h, self.n
        ro = data.view()
        ro.flags.writeable = False  # inputs are read-only views into the record
        entries = plan.entries
        # after t0 the blocks with held outputs (constants) are not called: their columns
        # are filled for every sample from the first one
        held = [e for e in entries if e.held]
        later = [e for e in entries if not e.held]
        check_all = len(plan.consumed) == plan.n_signals
        consumed = plan.consumed
        ones = np.ones(plan.n_signals if check_all else len(consumed))
        isfinite = math.isfinite
        logging = bool(self.logging)
        e = entries[0]
        phase = "outputs"
        t = t0
        for k in range(n + 1):
            t = t0 + k * h
            row = data[k]
            rorow = ro[k]
            stepping = []
            phase = "outputs"
            try:
                for e in later if k else entries:
                    every = e.every
                    if every != 1 and k % every:
                        row[e.lo : e.hi] = data[k - 1, e.lo : e.hi]  # zero-order hold
                        continue
                    ins = {p: rorow[lo:hi] for p, lo, hi in e.ins} if e.feedthrough else None
                    out = e.outputs(t, ins)
                    if k == 0:
                        self._validate_outputs(e, out, t)
                    for p, lo, hi in e.outs:
                        row[lo:hi] = out[p]
                    if e.steps:
                        stepping.append((e, ins))
                if k == 0:
                    for source in held:
                        data[1:, source.lo : source.hi] = row[source.lo : source.hi]
                if logging:
                    self._log(k, t)
                probe = rorow if check_all else rorow[consumed]
                if not isfinite(probe.dot(ones)):  # a BLAS sum: NaN and Inf propagate
                    self._find_non_finite(k)
                self.rows_done = k + 1
                if k == n:
                    break
                phase = "step"
                for e, ins in stepping:
                    if ins is None:
                        ins = {p: rorow[lo:hi] for p, lo, hi in e.ins}
                    e.step(t, e.period, ins)
                    for check in e.watches:
                        message = check(e.block)
                        if message:
                            raise self._divergence(e, t + e.period, message)
            except SimulationError:
                raise
            except Exception as exc:
                if phase == "outputs" and e.feedthrough:
                    # a block that chokes on NaN: report the NaN, not the symptom
                    self._find_non_finite(k, only=e)
                raise self._wrap(exc, e, phase, t) from exc
