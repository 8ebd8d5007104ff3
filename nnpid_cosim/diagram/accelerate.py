"""The accelerated run mode: one compiled C loop for the whole horizon (Simulink's Accelerator).

``Diagram.run(t_end, mode="accelerated")`` builds one CasADi function for one master step of
the whole diagram from the blocks' symbolic forms (:mod:`.symbolic`), with the semantics of
the Python master (:mod:`.run`): the execution order and feedthrough rules of
:mod:`.compile`, every block's outputs at sample k in that order, sampled blocks called only
on their ticks with their outputs held in between (zero-order hold), then the steps of the
blocks that tick, with the inputs of sample k. The function is written to C by CasADi, a C
loop over the samples is appended, and the source is compiled once with gcc
(:func:`nnpid_cosim.plants.compiled.compile_source`, cached on disk by the source's hash and
in the process by the diagram's structure: gains, constants and the plant's parameters are a
runtime input, so changing them between runs recompiles nothing). The whole horizon is then
one call, with no Python per step.

What the Python master checks is checked after the loop, from the recorded samples, and
raises the same error with the same message and the same partial result: the first input
that consumes a NaN or Inf (:class:`~.errors.NonFiniteSignalError`), a block's step error
reproduced by its form (the arm's Newton residual above its tolerance, its non-finite
state, a payload out of range), and the watches of :meth:`Diagram.watch`, replayed in
Python on the state after each of the block's steps (:class:`~.errors.DivergenceError`;
a check with a declared vectorised form, :func:`~nnpid_cosim.diagram.watch.weight_check`,
is first evaluated on all ticks at once with numpy). For that replay the loop keeps the
state of every watched block after each of its steps (8 bytes per state entry per sample).
Whichever happened first (in sample, phase and execution order) is the one reported, as
the Python master would have stopped there.

A diagram with a block that has no symbolic form is refused before anything runs
(:class:`AccelerationError`, naming the blocks and what is accepted): the mode never falls
back silently.
"""

from __future__ import annotations

import ctypes
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..blocks.compiled_calls import check_compile
from .compile import _Entry, _Plan
from .errors import (
    AccelerationError,
    NonFiniteSignalError,
    NotAcceleratedWarning,
    SimulationError,
)
from .fused_loop import LAST as _LAST
from .fused_loop import LOOPS as _LOOPS
from .fused_loop import _Loop, build_loop, structure_key
from .result import SimulationResult
from .run import _Run
from .symbolic import SymbolicStep, accepted_forms, has_symbolic_form, symbolic_form
from .watch import vectorised_form

__all__ = [
    "AccelerationError",
    "NotAcceleratedWarning",
    "check_accelerated",
    "resolve_auto",
    "last_build",
    "run_accelerated",
    "unsupported_blocks",
]


def unsupported_blocks(plan: _Plan) -> list[_Entry]:
    """The entries of ``plan`` whose blocks have no symbolic form."""
    return [e for e in plan.entries if not has_symbolic_form(e.block)]


def _refuse(plan: _Plan) -> None:
    problems = []
    missing = unsupported_blocks(plan)
    if missing:
        listed = ", ".join(f"{e.name!r} ({type(e.block).__name__})" for e in missing)
        problems.append(
            f"mode='accelerated' needs a symbolic (CasADi) form of every block; "
            f"{'these blocks have' if len(missing) > 1 else 'this block has'} none: {listed}. "
            "Accepted: " + "; ".join(accepted_forms()) + ". Run with mode='normal' instead"
        )
    raise AccelerationError(problems)


def last_build() -> dict[str, Any]:
    """What the last accelerated run spent on its loop: ``{"cached": bool, "library": path,
    "build": s, "generate": s, "compile": s}`` (``build``: the CasADi graph, ``generate``: the
    C source, ``compile``: gcc or loading a cached library; all 0 for a loop reused in the
    process)."""
    return dict(_LAST)


# -- the run -------------------------------------------------------------------------------


def _pointer(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


@dataclass
class _Prepared:
    """One run's forms, compiled loop (and its structure key) and loop inputs."""

    forms: list[SymbolicStep]
    loop: _Loop
    key: tuple
    times: np.ndarray
    x0: np.ndarray
    p: np.ndarray
    tab: np.ndarray


def _outputs(loop: _Loop, n: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Buffers for ``m`` runs of ``n`` steps: rows, monitors and final states (C order, the
    strides of the loop's batch entry)."""
    rows = np.empty((m, n + 1, max(loop.n_row, 1)))
    mon = np.empty((m, n + 1, max(loop.n_mon, 1)))
    return rows, mon, np.empty((m, max(loop.n_x, 1)))


class _AcceleratedRun(_Run):
    """:class:`~.run._Run` with the loop replaced by one call of the compiled horizon."""

    #: the blocks' CasADi functions compiled into the fused source (``compile="inline"``)
    #: rather than called in their own libraries (``"modular"``)
    inline = False

    def _loop(self) -> None:
        prepared = self.prepare()
        loop = prepared.loop
        rows, mon, x_end = _outputs(loop, self.n, 1)
        status = loop.function(self.n, _pointer(prepared.x0), _pointer(prepared.p),
                               _pointer(prepared.times), _pointer(prepared.tab), _pointer(rows),
                               _pointer(mon), _pointer(x_end))  # fmt: skip
        self.finish(prepared, rows[0], mon[0], x_end[0], status)

    def begin(self) -> _Prepared:
        """Initialise the blocks and :meth:`prepare` (a batch's first half of
        :meth:`execute`); on failure the blocks are terminated and the error raised."""
        self._start = _time.perf_counter()
        self._initialized: list[_Entry] = []
        try:
            for e in self.plan.entries:
                self._initialized.append(e)
                try:
                    e.block.initialize(self.t0)
                except Exception as exc:
                    raise self._wrap(exc, e, "initialize", self.t0) from exc
            return self.prepare()
        except BaseException as exc:
            self._terminate(self._initialized, exc, _time.perf_counter() - self._start)
            raise

    def end(self, prepared: _Prepared, rows, mon, x_end, status: int, seconds: float):
        """The second half of :meth:`execute` after the loop ran (in a batch): check, set
        the final state, terminate; the result (``seconds``: its share of the batch's C)."""
        start = _time.perf_counter()
        failure: BaseException | None = None
        try:
            self.finish(prepared, rows, mon, x_end, status)
        except BaseException as exc:
            failure = exc
            raise
        finally:
            wall = _time.perf_counter() - start + seconds + self._prepare_seconds
            self._terminate(self._initialized, failure, wall)
        return self.result(True, wall)

    def prepare(self) -> _Prepared:
        """The blocks' forms, the compiled loop of their structure, and its inputs."""
        start = _time.perf_counter()
        plan, n, h, t0 = self.plan, self.n, self.h, self.t0
        entries = plan.entries
        forms = []
        for e in entries:
            try:
                forms.append(symbolic_form(e.block, e.period, inline=self.inline))
            except Exception as exc:
                raise self._wrap(exc, e, "step", t0) from exc
        logs = []
        for s, (e, signal, port) in plan.log_ports.items():
            if s in self.log_columns:
                logs.append((entries.index(e), signal, port.width))
        logs.sort(key=lambda item: self.log_columns[f"{entries[item[0]].name}.{item[1]}"][0])
        watched = {i for i, e in enumerate(entries) if e.watches}
        key = structure_key(plan, forms, logs, watched)
        loop = _LOOPS.get(key)
        if loop is None:
            loop = _LOOPS[key] = build_loop(plan, forms, logs, watched)
            _LAST.update(cached=False, library=loop.path, **loop.seconds)
        else:
            _LAST.update(cached=True, library=loop.path, build=0.0, generate=0.0, compile=0.0)
        times = t0 + np.arange(n + 1) * h
        x0 = np.zeros(max(loop.n_x, 1))
        p = np.zeros(max(loop.n_p, 1))
        tab = np.zeros((n + 1, max(loop.n_tab, 1)))
        for e, f, s in zip(entries, forms, loop.slots, strict=True):
            x0[s.x[0] : s.x[1]] = f.x0
            p[s.p[0] : s.p[1]] = f.p
            if f.table is not None:
                tab[:, s.tab[0] : s.tab[1]] = self._table(e, f, times)
        self._prepare_seconds = _time.perf_counter() - start
        return _Prepared(forms, loop, key, times, x0, p, tab)

    def _table(self, e: _Entry, f: SymbolicStep, times: np.ndarray) -> np.ndarray:
        """The block's exogenous table, one row per sample (held between its ticks); a
        source's outputs are first checked as the Python master checks them at t0."""
        try:
            if not e.block.input_ports:
                self._validate_outputs(e, e.block.outputs(times[0], None), float(times[0]))
            values = np.asarray(f.table(times[:: e.every]), dtype=float)
        except Exception as exc:
            raise self._wrap(exc, e, "outputs", float(times[0])) from exc
        return np.repeat(values, e.every, axis=0)[: self.n + 1]

    def finish(self, prepared: _Prepared, rows, mon, x_end, status: int) -> None:
        """Take the loop's outputs: the record, the first failure, the final state."""
        plan, loop, forms = self.plan, prepared.loop, prepared.forms
        if status:
            raise SimulationError(
                f"the accelerated loop failed at sample {status - 1} (status {status})",
                block=plan.entries[0].name, time=self.t0 + max(status - 1, 0) * self.h,
                phase="step",
            )  # fmt: skip
        ns = plan.n_signals
        self.data[:] = rows[:, :ns]
        if self.logdata.shape[1]:
            self.logdata[:] = rows[:, ns : loop.n_row]
        failure = self._first_failure(forms, loop, mon, prepared.times)
        if failure is not None:
            k, exc = failure
            self.rows_done = k + 1
            self._replay_inputs(forms, prepared.times)
            raise exc
        self.rows_done = self.n + 1
        self._replay_inputs(forms, prepared.times)
        for f, s in zip(forms, loop.slots, strict=True):
            if f.set_state is not None and s.x[1] > s.x[0]:
                f.set_state(x_end[s.x[0] : s.x[1]].copy())

    def _replay_inputs(self, forms: list[SymbolicStep], times: np.ndarray) -> None:
        """Hand a block whose form asks for it (``extra["replay_inputs"]``, a Recorder) the
        times and input values of its ticks up to the last completed sample."""
        for e, f in zip(self.plan.entries, forms, strict=True):
            replay = f.extra.get("replay_inputs")
            if replay is not None:
                ticks = np.arange(0, self.rows_done, e.every)
                replay(times[ticks], {name: self.data[ticks, lo:hi] for name, lo, hi in e.ins})

    def _first_failure(self, forms, loop: _Loop, mon: np.ndarray, times: np.ndarray):
        """The first error the Python master would have raised: (sample, exception)."""
        plan, n, data = self.plan, self.n, self.data
        best: tuple | None = None  # (k, phase, entry, kind, exception)
        consumed = plan.consumed
        if consumed.size:
            bad = np.flatnonzero(~np.isfinite(data[:, consumed]).all(axis=1))
            for k in bad.tolist():
                try:
                    self._find_non_finite(k)
                except NonFiniteSignalError as exc:
                    best = (k, 0, 0, 0, exc)
                    break
        for i, (e, f, s) in enumerate(zip(plan.entries, forms, loop.slots, strict=True)):
            if f.check is None or f.update is None:
                continue
            ticks = np.arange(0, n, e.every)
            if best is not None:
                ticks = ticks[ticks <= best[0]]
            if not ticks.size:
                continue
            inputs = {name: data[ticks, lo:hi] for name, lo, hi in e.ins}
            inputs["t"] = times[ticks]
            if f.extra.get("state_from_outputs"):
                inputs["x"] = data[ticks, e.lo : e.hi]
            found = f.check(mon[ticks, s.monitor[0] : s.monitor[1]], inputs, ticks)
            if found is not None:
                j, error = found
                k = int(ticks[j])
                wrapped = self._wrap(error, e, "step", float(times[k]))
                wrapped.__cause__ = error
                candidate = (k, 1, i, 0, wrapped)
                if best is None or candidate[:4] < best[:4]:
                    best = candidate
        for i, (e, f, s) in enumerate(zip(plan.entries, forms, loop.slots, strict=True)):
            if not e.watches:
                continue
            limit = n - 1 if best is None else best[0]
            if best is not None and best[:4] < (limit, 1, i, 1):
                limit -= 1  # something stopped the run before this block's watch there
            found = self._first_watch(e, f, mon[:, s.trace[0] : s.trace[1]], limit)
            if found is not None:
                k, message = found
                best = (k, 1, i, 1, self._divergence(e, float(times[k]) + e.period, message))
        return None if best is None else (best[0], best[4])

    def _first_watch(self, e: _Entry, f: SymbolicStep, trace: np.ndarray, limit: int):
        """The first (sample, message) at which a watch of ``e`` reports, up to sample ``limit``.

        A watch is a Python callable on the block, so the block's state after each of its
        steps is set back into it and the watches are called as the master calls them. A
        check with a declared vectorised form (:func:`~nnpid_cosim.diagram.watch.weight_check`)
        is first looked at for all ticks at once: it
        passes wherever no weight exceeds its limit in magnitude (``abs`` and ``max`` do not
        round; NaN counts as exceeding), so it is called only from the first tick where one
        does (and tick by tick from there, should it still pass).
        """
        ticks = np.arange(0, limit + 1, e.every)
        if not ticks.size:
            return None
        setter = f.extra.get("fast_set_state") or f.set_state
        if trace.shape[1] and setter is None:
            raise AccelerationError(
                [f"block {e.name!r} ({type(e.block).__name__}) is watched, but its symbolic form "
                 "cannot set its state for the watch; run it with mode='normal'"]
            )  # fmt: skip
        arrays = f.extra.get("state_arrays", {})
        first = ticks.size  # index into ticks of the first tick any vectorised check fails
        slow = []
        for check in e.watches:
            form = vectorised_form(check)
            if form is None or form[0] not in arrays:
                slow.append(check)
                continue
            bound, (lo, hi) = form[1], arrays[form[0]]
            with np.errstate(invalid="ignore"):
                fine = np.max(np.abs(trace[ticks, lo:hi]), axis=1) <= bound
            bad = np.flatnonzero(~fine)
            if bad.size:
                first = min(first, int(bad[0]))

        def call_all(k: int) -> str | None:
            if trace.shape[1]:
                setter(trace[k])
            return next((m for m in (c(e.block) for c in e.watches) if m), None)

        for j in range(first if slow else 0):
            k = int(ticks[j])
            if trace.shape[1]:
                setter(trace[k])
            message = next((m for m in (c(e.block) for c in slow) if m), None)
            if message:
                return k, call_all(k) or message
        if first < ticks.size:
            k = int(ticks[first])
            message = call_all(k)
            if message:
                return k, message
            # not expected (the vectorised test is exact); continue tick by tick from there
            for j in range(first + 1, ticks.size):
                message = call_all(int(ticks[j]))
                if message:
                    return int(ticks[j]), message
        return None


def check_accelerated(plan: _Plan, record: Sequence[str] | None, compile: str) -> None:
    """Refuse what the accelerated mode cannot run (:class:`AccelerationError`, nothing run):
    a block without a symbolic form, a logged signal in ``record`` without one, an unknown
    ``compile``."""
    check_compile(compile)
    if unsupported_blocks(plan):
        _refuse(plan)
    unlogged = []
    for s in record or ():
        if s in plan.log_ports:
            e = plan.log_ports[s][0]
            try:
                has_log = symbolic_form(e.block, e.period).log is not None
            except Exception:  # noqa: BLE001 - reported, wrapped, when the run builds it
                continue
            if not has_log:
                unlogged.append(
                    f"record: the logged signal {s!r} of {type(e.block).__name__} has no "
                    "symbolic form, so mode='accelerated' cannot record it; record it with "
                    "mode='normal' or leave it out"
                )
    if unlogged:
        raise AccelerationError(unlogged)


def resolve_auto(plan: _Plan, record: Sequence[str] | None, compile: str) -> str:
    """``"accelerated"`` when the accelerated mode can run ``plan``, else ``"normal"`` with
    one :class:`NotAcceleratedWarning` naming the reason (the blocks without a symbolic
    form, a logged signal without one, no C compiler)."""
    import warnings

    from nnpid_cosim.plants.compiled import CompilerNotFoundError, _compiler

    try:
        check_accelerated(plan, record, compile)
        _compiler()
    except AccelerationError as exc:
        missing = unsupported_blocks(plan)
        if missing:
            listed = ", ".join(f"{e.name!r} ({type(e.block).__name__})" for e in missing)
            why = f"{'these blocks have' if len(missing) > 1 else 'this block has'} no " \
                  f"symbolic form: {listed}"  # fmt: skip
        else:
            why = "; ".join(exc.problems)
        warnings.warn(f"mode='auto' runs this diagram in normal mode (the Python master): "
                      f"{why}", NotAcceleratedWarning, stacklevel=3)  # fmt: skip
        return "normal"
    except CompilerNotFoundError as exc:
        warnings.warn(f"mode='auto' runs this diagram in normal mode: {exc}",
                      NotAcceleratedWarning, stacklevel=3)  # fmt: skip
        return "normal"
    return "accelerated"


def run_accelerated(
    plan: _Plan,
    t0: float,
    h: float,
    n: int,
    record: Sequence[str] | None,
    compile: str = "modular",
) -> SimulationResult:
    """Run ``plan`` over ``n`` steps in accelerated mode (see the module docstring).

    ``compile`` is ``"modular"`` (the fused step calls the blocks' own compiled libraries)
    or ``"inline"`` (their code is compiled into the fused source); see
    :mod:`.compiled_calls`.

    Raises
    ------
    AccelerationError
        A block has no symbolic form (nothing was run).
    NonFiniteSignalError, DivergenceError, SimulationError
        As the Python master, with the same partial result in ``.result``.
    nnpid_cosim.plants.compiled.CompilerNotFoundError
        No C compiler: the mode needs one.
    """
    check_accelerated(plan, record, compile)
    run = _AcceleratedRun(plan, t0, h, n, record)
    run.inline = compile == "inline"
    return run.execute()
