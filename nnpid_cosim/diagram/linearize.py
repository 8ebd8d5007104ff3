"""Linearising a whole diagram around an operating point (Simulink's linmod).

The diagram run by the master is a discrete-time system at its step h: the state
:math:`x` is every block's state stacked in execution order, and one step is

.. math::

    x_{k+1} = F(x_k, \\delta u_k), \\qquad y_k = G(x_k, \\delta u_k),

where :math:`\\delta u` are perturbations added at chosen input ports (the wire into
``"plant.u"`` carries its source's value plus :math:`\\delta u`) and :math:`y` chosen output
signals. :func:`linearize` returns :math:`A = \\partial F/\\partial x`,
:math:`B = \\partial F/\\partial \\delta u`, :math:`C = \\partial G/\\partial x`,
:math:`D = \\partial G/\\partial \\delta u` at the operating point as a discrete
``control.StateSpace`` (dt = h) with named inputs, outputs and states.

The Jacobians are assembled block by block through the wiring, in the master's execution
order (so a feedthrough chain composes exactly): every block contributes
:math:`x_b^+ \\approx A_b x_b + B_b u_b`, :math:`y_b \\approx C_b x_b + D_b u_b`, taken from

- the block's own ``jacobians(t, h, inputs) -> (A, B, C, D, method)`` where it has one:
  LinearPlant (its exact ZOH matrices), Gain, Sum and UnitDelay (exact), the arm plant (the
  CasADi Jacobian of its compiled step, exact derivatives of the map it simulates), a
  Model Exchange FMUBlock (its directional derivatives or central differences on its
  continuous states, discretised with a zero-order hold:
  :mod:`nnpid_cosim.blocks.fmu.linearization`);
- central finite differences otherwise, on the block's state (``get_state``/``set_state``,
  or a controller's ``pack_state``/``unpack_state``) and inputs.

The returned system says which was used per block in its attribute ``jacobians``
(``{"arm": "CasADi Jacobian", "ctl": "finite differences"}``). A block may say why it cannot
be linearised (``linearization_refusal() -> str | None``: a Co-Simulation FMUBlock); the
reasons are listed with the other problems before anything runs. The operating-point run
(``at=t``) leaves the blocks alive in their state at t (an FMU keeps its instance), and every
block is terminated at the end, as at the end of a run.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import control
import numpy as np

from ..blocks.base import Block, HasState, PacksState
from .bounds import check_run_size
from .compile import _Entry, _Plan
from .errors import DiagramError
from .run import _Run

if TYPE_CHECKING:
    from .core import Diagram

__all__ = ["linearize", "signal_name", "state_access"]

#: relative step of the central differences (times max(1, |value|))
FD_STEP = 1e-6


def state_access(
    block: Block,
) -> tuple[Callable[[], np.ndarray], Callable[[np.ndarray], None]] | None:
    """``(get, set)`` of a block's state as one flat float vector, or None when it has none
    that can be reached (the :class:`~nnpid_cosim.blocks.base.HasState` protocol, or a
    controller's :class:`~nnpid_cosim.blocks.base.PacksState`)."""
    if isinstance(block, HasState):
        return block.get_state, block.set_state
    if isinstance(block, PacksState):
        packs = block

        def put(x: np.ndarray) -> None:
            packs.state = packs.unpack_state(np.asarray(x, dtype=float))

        return lambda: np.asarray(packs.pack_state(), dtype=float), put
    return None


def signal_name(name: str, width: int) -> list[str]:
    """python-control names of the signal ``"arm.q"``: ``arm_q[1]`` .. (1-based) or
    ``plant_y`` for width 1 (python-control keeps '.' for its own subsystem paths)."""
    base = name.replace(".", "_")
    return [base] if width == 1 else [f"{base}[{i}]" for i in range(1, width + 1)]


def _state_names(name: str, block: Block, n: int) -> list[str]:
    listed = list(block.state_names() or [])
    if len(listed) != n:
        listed = [f"x[{i}]" for i in range(1, n + 1)]
    return [f"{name.replace('.', '_')}_{s}" for s in listed]


class _Snapshot:
    """The block's attributes, restored after every evaluation of the finite differences."""

    def __init__(self, block: Block) -> None:
        self.block = block
        try:
            self.saved = copy.deepcopy(vars(block))
            self.deep = True
        except Exception:  # noqa: BLE001 - compiled objects: restore references only
            self.saved = dict(vars(block))
            self.deep = False

    def restore(self) -> None:
        state = copy.deepcopy(self.saved) if self.deep else dict(self.saved)
        vars(self.block).clear()
        vars(self.block).update(state)


def _finite_differences(
    e: _Entry, t: float, h: float, u0: np.ndarray, access
) -> tuple[np.ndarray, ...]:
    block = e.block
    widths = [(p, hi - lo) for p, lo, hi in e.ins]
    x0 = access[0]() if access else np.zeros(0)
    snap = _Snapshot(block)

    def evaluate(x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        snap.restore()
        if access:
            access[1](x)
        ins, pos = {}, 0
        for p, w in widths:
            ins[p] = u[pos : pos + w].copy()
            pos += w
        out = block.outputs(t, ins if e.feedthrough else None)
        y = np.concatenate([np.atleast_1d(np.asarray(out[p], dtype=float)) for p, _, _ in e.outs])
        if access:
            block.step(t, h, ins)
            return y, np.asarray(access[0](), dtype=float).copy()
        return y, np.zeros(0)

    try:
        nx, nu = x0.size, u0.size
        y0, _ = evaluate(x0, u0)
        A = np.zeros((nx, nx))
        B = np.zeros((nx, nu))
        C = np.zeros((y0.size, nx))
        D = np.zeros((y0.size, nu))
        for j in range(nx):
            d = FD_STEP * max(1.0, abs(x0[j]))
            xp, xm = x0.copy(), x0.copy()
            xp[j] += d
            xm[j] -= d
            (yp, fp), (ym, fm) = evaluate(xp, u0), evaluate(xm, u0)
            A[:, j], C[:, j] = (fp - fm) / (2 * d), (yp - ym) / (2 * d)
        for j in range(nu):
            d = FD_STEP * max(1.0, abs(u0[j]))
            up, um = u0.copy(), u0.copy()
            up[j] += d
            um[j] -= d
            (yp, fp), (ym, fm) = evaluate(x0, up), evaluate(x0, um)
            B[:, j], D[:, j] = (fp - fm) / (2 * d), (yp - ym) / (2 * d)
    finally:
        snap.restore()
        if access:
            access[1](x0)
    if not e.feedthrough:
        D[:] = 0.0
    return A, B, C, D


class _RunToOperatingPoint(_Run):
    """A normal-mode run whose blocks are not terminated at its end (only on a failure):
    :func:`linearize` terminates them once it has linearised them."""

    def _terminate(self, entries, failure, wall):  # noqa: ANN001 - as _Run._terminate
        if failure is not None:
            super()._terminate(entries, failure, wall)


def _terminate_all(plan: _Plan) -> None:
    """Every block's terminate(), as at the end of a run (an FMU frees its instance)."""
    for e in plan.entries:
        try:
            e.block.terminate()
        except Exception:  # noqa: BLE001 - every block must get its terminate()
            pass


def _operating_point(diagram: Diagram, plan: _Plan, at: Any) -> float:
    """Put every block in the operating point's state; return its time t (s)."""
    if at is None or isinstance(at, Mapping):
        for e in plan.entries:
            e.block.initialize(diagram.t0)
        for name, x in dict(at or {}).items():
            e = next((e for e in plan.entries if e.name == name), None)
            access = None if e is None else state_access(e.block)
            if access is None:
                have = [e.name for e in plan.entries if state_access(e.block)]
                raise DiagramError(
                    [
                        f"linearize at: no block with a state named {name!r} (blocks with a "
                        f"state: {', '.join(have) or 'none'})"
                    ]  # fmt: skip
                )
            n = access[0]().size
            x = np.asarray(x, dtype=float).reshape(-1)
            if x.size != n:
                raise DiagramError([f"linearize at: the state of {name!r} has {n} entries, "
                                    f"got {x.size}"])  # fmt: skip
            access[1](x)
        return diagram.t0
    t = float(at)
    if t != diagram.t0:
        # the master's run to t, leaving every block alive in its state at t (an FMU too)
        run_plan = diagram._compile(t)
        n = check_run_size(t - diagram.t0, diagram.step, 1 + run_plan.n_signals) - 1
        _RunToOperatingPoint(run_plan, diagram.t0, diagram.step, n, []).execute()
    else:
        for e in plan.entries:
            e.block.initialize(diagram.t0)
    return t


def linearize(
    diagram: Diagram,
    inputs: Sequence[str],
    outputs: Sequence[str],
    at: float | Mapping[str, Sequence[float]] | None = None,
) -> control.StateSpace:
    """The diagram linearised at an operating point, as a discrete ``control.StateSpace``.

    Parameters
    ----------
    diagram : Diagram
        The diagram; every block with a state must run every step (no slower sample
        period) and let its state be read and set.
    inputs : sequence of str
        Input ports ``"block.port"`` where a perturbation enters (added to the wire).
    outputs : sequence of str
        Output signals ``"block.port"``.
    at : float, mapping or None
        The operating point: a time t (s), the states of a run at t (the diagram is run
        from t0 to t first); a mapping ``{block: state vector}`` (others at their initial
        state, at t0); None for the initial state at t0.

    Returns
    -------
    control.StateSpace
        ``dt`` = the step; inputs ``"arm_u[1]"``..., outputs ``"plant_y"`` (width 1) or
        ``"arm_q[1]"``... (python-control allows no '.' in names: "arm.q" becomes
        "arm_q"), states ``"arm_q[1]"`` or ``"ctl_x[1]"``...; the attribute
        ``jacobians`` maps each block to ``"exact"``, ``"CasADi Jacobian"`` or
        ``"finite differences"``.

    Raises
    ------
    DiagramError
        Unknown ports, a sampled block with a state, a block whose state cannot be reached,
        a block that refuses (a Co-Simulation FMUBlock).
    """
    plan = diagram._compile(None)
    h = diagram.step
    problems: list[str] = []
    in_ports: dict[str, tuple[_Entry, str, int]] = {}
    for e in plan.entries:
        for p, lo, hi in e.ins:
            in_ports[f"{e.name}.{p}"] = (e, p, hi - lo)
    for s in inputs:
        if s not in in_ports:
            problems.append(f"linearize: no input port {s!r}; input ports: {', '.join(in_ports)}")
    for s in outputs:
        if s not in plan.columns:
            problems.append(
                f"linearize: no output port {s!r}; output ports: {', '.join(plan.columns)}"
            )
    access = {e.name: state_access(e.block) for e in plan.entries}
    for e in plan.entries:
        own = e.block.has_jacobians()
        steps = type(e.block).step is not Block.step
        if e.every != 1 and (access[e.name] is not None or e.outs and (steps or e.ins)):
            problems.append(
                f"linearize: block {e.name!r} ({type(e.block).__name__}) runs every "
                f"{e.every} steps; the diagram is then not one linear system at the step "
                f"{h:g} s (give it sample_period = None or the step)"
            )
        refused = e.block.linearization_refusal()
        if refused:
            problems.append(f"linearize: block {e.name!r} ({type(e.block).__name__}) {refused}")
        elif not own and access[e.name] is None and type(e.block).step is not Block.step:
            problems.append(
                f"linearize: block {e.name!r} ({type(e.block).__name__}) has a step() but its "
                "state cannot be read and set (give it get_state() and set_state(x), or "
                "jacobians(t, h, inputs))"
            )
    if problems:
        raise DiagramError(problems)

    try:
        t = _operating_point(diagram, plan, at)
        return _assemble(plan, t, h, inputs, outputs, access, in_ports)
    finally:
        _terminate_all(plan)


def _block_jacobians(
    plan: _Plan, t: float, h: float, access: dict[str, Any], row: np.ndarray
) -> tuple[dict[str, tuple[np.ndarray, ...]], dict[str, str], dict[str, tuple[int, int]], list]:
    """Every block's ``(A, B, C, D)`` at the operating point's signals ``row``, the method
    used, its slice of the stacked state and the state names."""
    blocks: dict[str, tuple[np.ndarray, ...]] = {}
    methods: dict[str, str] = {}
    x_slices: dict[str, tuple[int, int]] = {}
    state_names: list[str] = []
    nx = 0
    for e in plan.entries:
        u0 = np.concatenate([row[lo:hi] for _, lo, hi in e.ins]) if e.ins else np.zeros(0)
        if e.block.has_jacobians():
            ins = {p: row[lo:hi].copy() for p, lo, hi in e.ins}
            A, B, C, D, method = e.block.jacobians(t, h, ins)
        elif access[e.name] is None and not (e.ins and e.outs):
            A, B = np.zeros((0, 0)), np.zeros((0, u0.size))
            C, D = np.zeros((e.hi - e.lo, 0)), np.zeros((e.hi - e.lo, u0.size))
            method = "constant" if e.outs else "sink"
        else:
            A, B, C, D = _finite_differences(e, t, h, u0, access[e.name])
            method = "finite differences"
        A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D))
        n = A.shape[0] if A.size else (C.shape[1] if C.ndim == 2 else 0)
        blocks[e.name] = (A.reshape(n, n), B.reshape(n, u0.size), C.reshape(e.hi - e.lo, n),
                          D.reshape(e.hi - e.lo, u0.size))  # fmt: skip
        methods[e.name] = method
        x_slices[e.name] = (nx, nx + n)
        state_names += _state_names(e.name, e.block, n)
        nx += n
    return blocks, methods, x_slices, state_names


def _assemble(
    plan: _Plan,
    t: float,
    h: float,
    inputs: Sequence[str],
    outputs: Sequence[str],
    access: dict[str, Any],
    in_ports: dict[str, tuple[_Entry, str, int]],
) -> control.StateSpace:
    """The blocks' Jacobians at the operating point (the blocks in their state at t),
    composed through the wiring in execution order."""
    # the operating point's signals (the outputs pass of the master at t)
    row = np.zeros(plan.n_signals)
    for e in plan.entries:
        ins = {p: row[lo:hi].copy() for p, lo, hi in e.ins} if e.feedthrough else None
        out = e.block.outputs(t, ins)
        for p, lo, hi in e.outs:
            row[lo:hi] = out[p]

    blocks, methods, x_slices, state_names = _block_jacobians(plan, t, h, access, row)
    nx = len(state_names)

    du_slices: dict[str, tuple[int, int]] = {}
    nu = 0
    input_names: list[str] = []
    for s in inputs:
        w = in_ports[s][2]
        du_slices[s] = (nu, nu + w)
        input_names += signal_name(s, w)
        nu += w

    # signal sensitivities, in execution order (feedthrough inputs come from earlier blocks)
    Sx = np.zeros((plan.n_signals, nx))
    Su = np.zeros((plan.n_signals, nu))

    def input_sens(e: _Entry) -> tuple[np.ndarray, np.ndarray]:
        rows_x, rows_u = [], []
        for p, lo, hi in e.ins:
            ux, uu = Sx[lo:hi].copy(), Su[lo:hi].copy()
            key = f"{e.name}.{p}"
            if key in du_slices:
                a, b = du_slices[key]
                uu[:, a:b] += np.eye(hi - lo)
            rows_x.append(ux)
            rows_u.append(uu)
        if not rows_x:
            return np.zeros((0, nx)), np.zeros((0, nu))
        return np.vstack(rows_x), np.vstack(rows_u)

    for e in plan.entries:
        A, B, C, D = blocks[e.name]
        a, b = x_slices[e.name]
        Sx[e.lo : e.hi, a:b] += C
        if e.feedthrough and D.size:
            ux, uu = input_sens(e)
            Sx[e.lo : e.hi] += D @ ux
            Su[e.lo : e.hi] += D @ uu
    Ax = np.zeros((nx, nx))
    Bu = np.zeros((nx, nu))
    for e in plan.entries:
        A, B, _, _ = blocks[e.name]
        a, b = x_slices[e.name]
        if b == a:
            continue
        Ax[a:b, a:b] += A
        if B.size:
            ux, uu = input_sens(e)
            Ax[a:b] += B @ ux
            Bu[a:b] += B @ uu
    out_rows: list[int] = []
    output_names: list[str] = []
    for s in outputs:
        lo, hi = plan.columns[s]
        out_rows += range(lo, hi)
        output_names += signal_name(s, hi - lo)
    sys = control.ss(Ax, Bu, Sx[out_rows], Su[out_rows], h, inputs=input_names,
                     outputs=output_names, states=state_names or None)  # fmt: skip
    sys.jacobians = methods
    return sys
