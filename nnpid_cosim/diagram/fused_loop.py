"""The fused step of a diagram and its compiled loop (the build half of the accelerated mode).

:func:`build_loop` turns a run plan and its blocks' symbolic forms into one CasADi function for
one master step of the whole diagram, ``(x, p, t, k, tab) -> (x_next, row, mon)``, with the
semantics of the Python master (see :mod:`.accelerate`); CasADi writes it to C, a C loop over
the samples and a batch entry over runs are appended, and gcc compiles it once
(:func:`nnpid_cosim.plants.compiled.compile_source`, linked against the blocks' own libraries,
cached on disk by the hash of the source and of those libraries). :data:`LOOPS` caches the
compiled loops of the process by the diagram's structure.
"""

from __future__ import annotations

import ctypes
import time as _time
from dataclasses import dataclass
from typing import Any

from .compile import _Plan
from .symbolic import SymbolicStep

__all__ = ["LOOPS", "build_loop", "fused_step", "structure_key"]

_STEP_NAME = "nnpid_accel_step"
_LOOP_NAME = "nnpid_accel_loop"
_BATCH_NAME = "nnpid_accel_batch"
#: the compiler's optimisation level: -O2 as the controllers' laws (the NNPID-AC loop runs
#: 20 % faster than at -O1; the arm's step alone is as fast at -O1, which compiles faster)
_OPTIMIZATION = "-O2"


@dataclass
class _Slot:
    """Where one entry's pieces live in the fused function's vectors."""

    x: tuple[int, int]  # its state in x
    hold: tuple[int, int]  # its held outputs (and logs) in x, sampled blocks only
    p: tuple[int, int]
    tab: tuple[int, int]
    monitor: tuple[int, int]  # its monitor values in mon
    trace: tuple[int, int]  # its state after the step in mon (watched blocks only)


@dataclass
class _Loop:
    """A compiled loop for one diagram structure."""

    library: Any
    function: Any  # the ctypes entry of the loop
    batch: Any  # the ctypes entry of the batch of loops
    n_x: int
    n_p: int
    n_tab: int
    n_row: int
    n_mon: int
    slots: list[_Slot]
    path: str
    seconds: dict[str, float]


#: the compiled loops of this process, by structure key
LOOPS: dict[tuple, _Loop] = {}
#: what the last accelerated run spent on its loop (see :func:`.accelerate.last_build`)
LAST: dict[str, Any] = {}


def _column(value: Any, width: int, what: str):
    import casadi as ca

    v = ca.MX(value) if not isinstance(value, ca.MX) else value
    if v.numel() == 1 and width > 1:
        v = ca.repmat(v, width, 1)
    if v.shape != (width, 1):
        if v.numel() == width:
            v = ca.reshape(v, width, 1)
        else:
            raise ValueError(f"{what}: the symbolic form gives shape {v.shape}, expected {width}")
    return v


def _split(symbol, sizes: list[int]) -> list:
    import casadi as ca

    offsets = [0]
    for s in sizes:
        offsets.append(offsets[-1] + s)
    if offsets[-1] == 0:
        return [ca.MX(0, 1) for _ in sizes]
    parts = ca.vertsplit(symbol, offsets)
    return [parts[i] if sizes[i] else ca.MX(0, 1) for i in range(len(sizes))]


def structure_key(
    plan: _Plan, forms: list[SymbolicStep], logs: list[tuple[int, str, int]], watched: set[int]
) -> tuple:
    """The key of the compiled loop of a diagram's structure: two diagrams with the same key
    run in the same library (the blocks' form keys, periods, feedthrough, ports, state and
    parameter sizes, tables, updates and watches, the record's width and the logged signals;
    numbers that are parameters of the forms are not in it).

    Parameters
    ----------
    plan : _Plan
        The compiled plan of the diagram (its entries in run order).
    forms : list of SymbolicStep
        Each entry's symbolic form, in the plan's order.
    logs : list of (int, str, int)
        The logged signals: entry index, name, width.
    watched : set of int
        The indices of the entries that have a watch.
    """
    parts: list[tuple] = [tuple(str(lib) for f in forms for lib in f.libraries)]
    for i, (e, f) in enumerate(zip(plan.entries, forms, strict=True)):
        parts.append((
            f.key, e.every, e.feedthrough, tuple(e.outs), tuple(e.ins), f.x0.size, f.p.size,
            f.table_width, f.update is not None, i in watched,
        ))  # fmt: skip
    return (plan.n_signals, tuple(parts), tuple(logs))


def _wire(column: dict[tuple[int, int], Any], lo: int, hi: int) -> Any:
    """The expression of record columns ``lo:hi``: an output port, or elements of one (an
    element wire, ``"arm.q[2] -> x.u"``)."""
    if (lo, hi) in column:
        return column[(lo, hi)]
    a, b = next((a, b) for a, b in column if a <= lo and hi <= b)
    return column[(a, b)][lo - a : hi - a]


def _outputs_phase(entries, forms: list[SymbolicStep], logs, xs, ps, tabs, t, k):
    """Every block's outputs (and logged signals) at sample k in execution order, sampled
    blocks held between their ticks: ``(column, log_values, used_ins, ticks, hold_next)``."""
    import casadi as ca

    column: dict[tuple[int, int], Any] = {}
    log_values: dict[tuple[int, str], Any] = {}
    used_ins: dict[int, Any] = {}
    ticks: dict[int, Any] = {}
    hold_next: list[Any] = []
    for i, (e, f) in enumerate(zip(entries, forms, strict=True)):
        xe, held = xs[2 * i], xs[2 * i + 1]
        ins = {name: _wire(column, lo, hi) for name, lo, hi in e.ins} if e.feedthrough else None
        used_ins[i] = ins
        out = f.outputs(t, xe, ps[i], ins, tabs[i])
        values = [_column(out[name], hi - lo, f"'{e.name}.{name}'") for name, lo, hi in e.outs]
        mine = [(s, w) for j, s, w in logs if j == i]
        if mine and f.log is not None:  # a logged signal asked for has a form (checked)
            logged = f.log(t, xe, ps[i], ins, tabs[i])
            values += [_column(logged[s], w, f"logged '{e.name}.{s}'") for s, w in mine]
        if e.every != 1:
            tick = ca.fmod(k, float(e.every)) == 0
            ticks[i] = tick
            now = ca.vertcat(*values)
            now = _select(tick, now, held)
            hold_next.append(now)
            values = _split(now, [v.numel() for v in values]) if len(values) != 1 else [now]
        else:
            hold_next.append(ca.MX(0, 1))
        for (_, lo, hi), v in zip(e.outs, values, strict=False):
            column[(lo, hi)] = v
        for (s, _), v in zip(mine, values[len(e.outs) :], strict=True):
            log_values[(i, s)] = v
    return column, log_values, used_ins, ticks, hold_next


def _build(plan: _Plan, forms: list[SymbolicStep], logs, watched: set[int]):
    """The fused step ``(x, p, t, k, tab) -> (x_next, row, mon)`` and the slots."""
    import casadi as ca

    entries = plan.entries
    hold_sizes = []
    for i, e in enumerate(entries):
        width = e.hi - e.lo + sum(w for j, _, w in logs if j == i)
        hold_sizes.append(width if e.every != 1 else 0)
    x_sizes = []
    for f, hs in zip(forms, hold_sizes, strict=True):
        x_sizes += [f.x0.size, hs]
    n_x, n_p = sum(x_sizes), sum(f.p.size for f in forms)
    n_tab = sum(f.table_width for f in forms)
    x, p, tab = ca.MX.sym("x", n_x), ca.MX.sym("p", n_p), ca.MX.sym("tab", n_tab)
    t, k = ca.MX.sym("t"), ca.MX.sym("k")
    xs = _split(x, x_sizes)
    ps = _split(p, [f.p.size for f in forms])
    tabs = _split(tab, [f.table_width for f in forms])
    column, log_values, used_ins, ticks, hold_next = _outputs_phase(
        entries, forms, logs, xs, ps, tabs, t, k
    )
    x_next, monitors, slots = [], [], []
    xo = po = to = mo = 0
    for i, (e, f) in enumerate(zip(entries, forms, strict=True)):
        xe = xs[2 * i]
        nx, hs = f.x0.size, hold_sizes[i]
        monitor_slot = trace_slot = (mo, mo)
        if f.update is not None:
            ins = used_ins[i] if e.feedthrough else None
            if ins is None:
                ins = {name: _wire(column, lo, hi) for name, lo, hi in e.ins}
            new, monitor = f.update(t, xe, ps[i], ins, tabs[i])
            new = _column(new, nx, f"the next state of '{e.name}'") if nx else ca.MX(0, 1)
            if monitor is not None and monitor.numel():
                monitor = ca.reshape(monitor, monitor.numel(), 1)
                monitors.append(monitor)
                monitor_slot = (mo, mo + monitor.numel())
                mo += monitor.numel()
            trace_slot = (mo, mo)
            if i in watched and nx:
                monitors.append(new)
                trace_slot = (mo, mo + nx)
                mo += nx
            if e.every != 1 and nx:
                new = _select(ticks[i], new, xe)
            x_next.append(new)
        else:
            x_next.append(xe)
        x_next.append(hold_next[i])
        slots.append(_Slot((xo, xo + nx), (xo + nx, xo + nx + hs), (po, po + f.p.size),
                           (to, to + f.table_width), monitor_slot, trace_slot))  # fmt: skip
        xo += nx + hs
        po += f.p.size
        to += f.table_width
    row = [column[(lo, hi)] for e in entries for _, lo, hi in e.outs]
    row += [log_values[(i, s)] for i, s, _ in logs]
    function = ca.Function(
        _STEP_NAME, [x, p, t, k, tab],
        [ca.vertcat(*x_next) if n_x else ca.MX(0, 1), ca.vertcat(*row),
         ca.vertcat(*monitors) if monitors else ca.MX(0, 1)],
        ["x", "p", "t", "k", "tab"], ["x_next", "row", "mon"],
    )  # fmt: skip
    return function, slots, (n_x, n_p, n_tab, mo)


def fused_step(
    plan: _Plan,
    forms: list[SymbolicStep],
    logs: list[tuple[int, str, int]] = (),  # type: ignore[assignment]
    watched: set[int] = frozenset(),  # type: ignore[assignment]
):
    """The fused step of one master step of ``plan`` (what :func:`build_loop` compiles).

    Returns ``(function, slots, (n_x, n_p, n_tab, n_mon))``: the CasADi function ``(x, p,
    t, k, tab) -> (x_next, row, mon)`` (``t`` the sample time in s, ``k`` the sample index,
    ``row`` the plan's signals then the ``logs`` ``(entry index, signal, width)``), where
    each entry's pieces live in those vectors (:class:`_Slot`), and their lengths. Used by
    the diagram FMU (:mod:`nnpid_cosim.fmus.diagram_fmu`) with the blocks' code inlined.
    """
    return _build(plan, forms, list(logs), set(watched))


def _select(cond, a, b):
    import casadi as ca

    return ca.if_else(cond, a, b, True)


_DRIVER = """
#include <stdlib.h>
#include <string.h>

/* the whole horizon: the fused step at samples 0..n; rows and monitors row-major */
int {loop}(long long n, const casadi_real* x0, const casadi_real* p, const casadi_real* t,
           const casadi_real* tab, casadi_real* rows, casadi_real* mon, casadi_real* x_end) {{
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  long long k;
  int status = 0;
  {step}_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const casadi_real** arg = malloc(sizeof(casadi_real*) * (sz_arg > 5 ? sz_arg : 5));
  casadi_real** res = malloc(sizeof(casadi_real*) * (sz_res > 3 ? sz_res : 3));
  casadi_int* iw = malloc(sizeof(casadi_int) * (sz_iw > 1 ? sz_iw : 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (sz_w > 1 ? sz_w : 1));
  casadi_real* xa = malloc(sizeof(casadi_real) * {nx1});
  casadi_real* xb = malloc(sizeof(casadi_real) * {nx1});
  casadi_real kd;
  if (!arg || !res || !iw || !w || !xa || !xb) status = -1;
  if (status == 0) memcpy(xa, x0, sizeof(casadi_real) * {nx});
  for (k = 0; status == 0 && k <= n; ++k) {{
    casadi_real* swap;
    kd = (casadi_real)k;
    arg[0] = xa; arg[1] = p; arg[2] = t + k; arg[3] = &kd; arg[4] = tab + k * {ntab};
    res[0] = xb; res[1] = rows + k * {nrow}; res[2] = mon + k * {nmon};
    if (k == n) memcpy(x_end, xa, sizeof(casadi_real) * {nx});
    if ({step}(arg, res, iw, w, 0)) status = (int)(k + 1);
    swap = xa; xa = xb; xb = swap;
  }}
  free(arg); free(res); free(iw); free(w); free(xa); free(xb);
  return status;
}}

/* m runs of one structure: run i's inputs and outputs at its offset (row-major blocks) */
void {batch}(long long m, long long n, const casadi_real* x0, const casadi_real* p,
             const casadi_real* t, const casadi_real* tab, casadi_real* rows, casadi_real* mon,
             casadi_real* x_end, int* status) {{
  long long i;
  for (i = 0; i < m; ++i)
    status[i] = {loop}(n, x0 + i * {nx1}, p + i * {np1}, t, tab + i * (n + 1) * {ntab1},
                       rows + i * (n + 1) * {nrow1}, mon + i * (n + 1) * {nmon1},
                       x_end + i * {nx1});
}}
"""


def _libraries(forms: list[SymbolicStep]) -> list:
    """The blocks' libraries the fused step calls, each once, in order."""
    out: list = []
    for f in forms:
        out += [lib for lib in f.libraries if lib not in out]
    return out


def build_loop(plan, forms, logs, watched) -> _Loop:
    """Generate, compile and load the fused loop of a diagram (the C of its CasADi step and
    the driver over the horizon); the arguments are those of :func:`structure_key`. The
    build's times (s) are in the loop's ``seconds``."""
    from nnpid_cosim.plants.compiled import compile_source, generate_source

    start = _time.perf_counter()
    function, slots, (n_x, n_p, n_tab, n_mon) = _build(plan, forms, logs, watched)
    built = _time.perf_counter()
    n_row = plan.n_signals + sum(w for _, _, w in logs)
    source = generate_source(function) + _DRIVER.format(
        loop=_LOOP_NAME, batch=_BATCH_NAME, step=_STEP_NAME, nx=n_x, nx1=max(n_x, 1),
        np1=max(n_p, 1), ntab=n_tab, ntab1=max(n_tab, 1), nrow=n_row, nrow1=max(n_row, 1),
        nmon=n_mon, nmon1=max(n_mon, 1),
    )  # fmt: skip
    generated = _time.perf_counter()
    path = compile_source(
        source, "nnpid_accel", optimization=_OPTIMIZATION, libraries=_libraries(forms)
    )
    library = ctypes.CDLL(str(path))
    entry = getattr(library, _LOOP_NAME)
    dp = ctypes.POINTER(ctypes.c_double)
    entry.argtypes = [ctypes.c_longlong, dp, dp, dp, dp, dp, dp, dp]
    entry.restype = ctypes.c_int
    batch = getattr(library, _BATCH_NAME)
    batch.argtypes = [ctypes.c_longlong, ctypes.c_longlong, dp, dp, dp, dp, dp, dp, dp,
                      ctypes.POINTER(ctypes.c_int)]  # fmt: skip
    batch.restype = None
    done = _time.perf_counter()
    seconds = {"build": built - start, "generate": generated - built, "compile": done - generated}
    return _Loop(library, entry, batch, n_x, n_p, n_tab, n_row, n_mon, slots, str(path), seconds)
