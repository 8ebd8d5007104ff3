"""Linearising a Model Exchange FMU at its current point, for ``Diagram.linearize``.

A Model Exchange FMU shows its continuous states, so at the operating point
:math:`(t, x_0, u_0)` its continuous-time linearisation is

.. math::

    A = \\frac{\\partial f}{\\partial x}, \\quad B = \\frac{\\partial f}{\\partial u}, \\quad
    C = \\frac{\\partial g}{\\partial x}, \\quad D = \\frac{\\partial g}{\\partial u},
    \\qquad \\dot x = f(x, u), \\; y = g(x, u),

taken from the FMU's directional derivatives (``fmi2GetDirectionalDerivative`` /
``fmi3GetDirectionalDerivative``, one seed per state and input) where the FMU provides them
and every variable involved is a scalar, else from central differences through
``SetContinuousStates`` / ``Set<T>`` and ``GetDerivatives`` / ``Get<T>`` (step
:math:`10^{-6} \\max(1, |z_j|)`). The block holds its inputs over the master's step h (zero
order hold), so its discrete linearisation is the exact ZOH discretisation

.. math::

    \\begin{bmatrix} A_d & B_d \\\\ 0 & I \\end{bmatrix}
    = \\exp\\left(h \\begin{bmatrix} A & B \\\\ 0 & 0 \\end{bmatrix}\\right),
    \\qquad C_d = C, \\; D_d = D,

the derivative of the exact flow over one step at an equilibrium (away from one, to first
order in h; the solver's own error is not part of it).

Only Real inputs and outputs have derivatives: the columns of Integer and Boolean inputs and
the rows of such outputs are zero. The FMU is left as it was: its state is saved with
``fmi2GetFMUstate`` / ``fmi3GetFMUState`` and set back afterwards (an FMU without
``canGetAndSetFMUstate`` gets its continuous states and inputs set back), and the block's
integrator is not touched, so a run continued afterwards is the run that never linearised.

A Co-Simulation FMU keeps its states inside: FMI gives no call that sets them, so the step
map cannot be differentiated with respect to them; it is refused (:func:`refusal`).
"""

from __future__ import annotations

import ctypes
from collections.abc import Mapping
from typing import Any

import numpy as np

from .errors import FMUError
from .instance import ValueGroup

__all__ = [
    "FD_STEP",
    "continuous_jacobians",
    "discrete_jacobians",
    "read_states",
    "refusal",
    "write_states",
    "zoh",
]

#: relative step of the central differences (times max(1, |value|))
FD_STEP = 1e-6


def refusal(block: Any) -> str | None:
    """Why ``block`` (an FMUBlock) cannot be linearised, or None when it can."""
    if block.interface == "model-exchange":
        return None
    other = block.model_description.modelExchange is not None
    hint = (
        f"; {block.path.name} has a Model Exchange interface: use "
        "FMUBlock(..., interface='model-exchange')"
        if other
        else f"; {block.path.name} has no Model Exchange interface"
    )
    return (
        "is a Co-Simulation FMU: its states are inside the FMU and FMI has no call that "
        "sets them, so its step cannot be differentiated with respect to them (linearize "
        "supports Model Exchange FMUs, whose continuous states are set with "
        f"SetContinuousStates){hint}"
    )


def read_states(fmu: Any, t: float) -> np.ndarray:
    """The continuous states of a Model Exchange FMU instance (``GetContinuousStates``)."""
    nx = fmu.counts(t)[0]
    buf = (ctypes.c_double * max(nx, 1))()
    if nx:
        fmu.get_states(buf, nx, t)
    return np.array(buf[:nx], dtype=float)


def write_states(fmu: Any, t: float, x: Any) -> None:
    """Set the continuous states of a Model Exchange FMU instance; refuses a vector of
    the wrong size or with non-finite entries, naming both."""
    nx = fmu.counts(t)[0]
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.size != nx or not np.all(np.isfinite(x)):
        raise FMUError(
            f"FMU {fmu.model_identifier!r}: set_state takes {nx} finite continuous states, "
            f"got {x.size} values{'' if np.all(np.isfinite(x)) else ' with NaN or Inf'}"
        )
    if nx:
        fmu.set_states((ctypes.c_double * nx)(*x), nx, t)


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A_d, B_d)``: the zero-order-hold discretisation over h (s), from one matrix
    exponential of the augmented matrix (see the module docstring)."""
    from scipy.linalg import expm

    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(h * M)
    return E[:n, :n], E[:n, n:]


class _Point:
    """The FMU of a running Model Exchange block at its operating point (t, x0, u0)."""

    def __init__(self, block: Any, t: float, inputs: Mapping[str, np.ndarray]) -> None:
        run = block._run
        if run is None or block.interface != "model-exchange":
            raise FMUError(
                f"FMU {block.model_identifier!r}: jacobians() needs an initialized Model "
                "Exchange block"
            )
        self.fmu, self.run, self.t = run.fmu, run, t
        self.model = block.model_identifier
        self.nx = self.fmu.counts(t)[0]
        self.x_buf = (ctypes.c_double * max(self.nx, 1))()
        self.dx_buf = (ctypes.c_double * max(self.nx, 1))()
        major = self.fmu.fmi_major
        # one group per input port, in the order of ``inputs``, and the outputs' layout
        self.in_ports = [block.port_map[p] for p in inputs]
        self.in_groups = [ValueGroup(p.type, [p], major) for p in self.in_ports]
        self.u0 = {p: np.asarray(v, dtype=float).reshape(-1) for p, v in inputs.items()}
        self.out_ports = list(block._out_map)
        self.nu = sum(p.width for p in self.in_ports)
        self.ny = sum(p.width for p in self.out_ports)

    # -- reading and setting ---------------------------------------------------------------

    def states(self) -> np.ndarray:
        if self.nx:
            self.fmu.get_states(self.x_buf, self.nx, self.t)
        return np.array(self.x_buf[: self.nx], dtype=float)

    def set_states(self, x: np.ndarray) -> None:
        if self.nx:
            self.x_buf[: self.nx] = [float(v) for v in x]
            self.fmu.set_states(self.x_buf, self.nx, self.t)

    def set_inputs(self, u: Mapping[str, np.ndarray]) -> None:
        for g in self.in_groups:
            g.from_signals(u, self.model)
            self.fmu.call(g.set_function, self.t, *g.args())

    def read_inputs(self) -> dict[str, np.ndarray]:
        return self.fmu.read(self.in_groups, self.t)

    def evaluate(self) -> tuple[np.ndarray, np.ndarray]:
        """``(xdot, y)`` at the FMU's current states and inputs (Real outputs; others 0)."""
        if self.nx:
            self.fmu.get_derivatives(self.dx_buf, self.nx, self.t)
        values = self.fmu.read(self.run.out_groups, self.t)
        y = np.concatenate(
            [values[p.name] if p.kind == "real" else np.zeros(p.width) for p in self.out_ports]
            or [np.zeros(0)]
        )
        return np.array(self.dx_buf[: self.nx], dtype=float), y

    # -- the two ways to the Jacobians -------------------------------------------------------

    def finite_differences(self, x0: np.ndarray) -> tuple[np.ndarray, ...]:
        nx, nu, ny = self.nx, self.nu, self.ny
        A, B = np.zeros((nx, nx)), np.zeros((nx, nu))
        C, D = np.zeros((ny, nx)), np.zeros((ny, nu))
        for j in range(nx):
            d = FD_STEP * max(1.0, abs(x0[j]))
            rows = []
            for sign in (1.0, -1.0):
                x = x0.copy()
                x[j] += sign * d
                self.set_states(x)
                rows.append(self.evaluate())
            self.set_states(x0)
            A[:, j] = (rows[0][0] - rows[1][0]) / (2 * d)
            C[:, j] = (rows[0][1] - rows[1][1]) / (2 * d)
        col = 0
        for port in self.in_ports:
            for k in range(port.width):
                if port.kind == "real":
                    value = self.u0[port.name]
                    d = FD_STEP * max(1.0, abs(value[k]))
                    rows = []
                    for sign in (1.0, -1.0):
                        moved = value.copy()
                        moved[k] += sign * d
                        self.set_inputs({**self.u0, port.name: moved})
                        rows.append(self.evaluate())
                    self.set_inputs(self.u0)
                    B[:, col] = (rows[0][0] - rows[1][0]) / (2 * d)
                    D[:, col] = (rows[0][1] - rows[1][1]) / (2 * d)
                col += 1
        return A, B, C, D

    def directional_derivatives(self, state_vrs: list[int]) -> tuple[np.ndarray, ...]:
        fmu = self.fmu
        der_vrs = [u.variable.valueReference for u in fmu.model_description.derivatives]
        out_vrs: list[int] = []
        out_rows: list[int] = []
        row = 0
        for p in self.out_ports:
            if p.kind == "real":
                out_vrs += list(p.value_references)
                out_rows += range(row, row + p.width)
            row += p.width
        in_vrs: list[int] = []
        in_cols: list[int] = []
        col = 0
        for p in self.in_ports:
            if p.kind == "real":
                in_vrs += list(p.value_references)
                in_cols += range(col, col + p.width)
            col += p.width
        unknowns, knowns = der_vrs + out_vrs, state_vrs + in_vrs
        J = np.zeros((len(unknowns), len(knowns)))
        name = f"fmi{fmu.fmi_major}GetDirectionalDerivative"
        for j in range(len(knowns)):
            seed = [0.0] * len(knowns)
            seed[j] = 1.0
            with fmu.guard(name, self.t):
                J[:, j] = fmu.fmu.getDirectionalDerivative(unknowns, knowns, seed)
        nx = self.nx
        A, B = J[:nx, :nx], np.zeros((nx, self.nu))
        C, D = np.zeros((self.ny, nx)), np.zeros((self.ny, self.nu))
        B[:, in_cols] = J[:nx, nx:]
        C[out_rows] = J[nx:, :nx]
        D[np.ix_(out_rows, in_cols)] = J[nx:, nx:]
        return A, B, C, D

    def scalar_state_vrs(self) -> list[int] | None:
        """The states' value references when directional derivatives can be asked for
        (the FMU provides them, every state, Real input and output is a scalar)."""
        md = self.fmu.model_description
        spec = md.modelExchange
        provides = getattr(spec, "providesDirectionalDerivative", False) or getattr(
            spec, "providesDirectionalDerivatives", False
        )
        if not provides or len(md.derivatives) != self.nx:
            return None
        ports = [p for p in self.in_ports + self.out_ports if p.kind == "real"]
        if any(len(p.value_references) != p.width for p in ports):
            return None  # FMI 3.0 arrays: one reference, many values
        states = [u.variable.derivative for u in md.derivatives]
        if any(s is None for s in states):
            return None
        return [s.valueReference for s in states]


def continuous_jacobians(
    block: Any, t: float, inputs: Mapping[str, np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, str]:
    """``(A, B, C, D, method)`` of a Model Exchange FMUBlock in continuous time.

    Parameters
    ----------
    block : FMUBlock
        An initialized Model Exchange block; its FMU's continuous states (units of the
        FMU's state variables) are the operating point's x.
    t : float
        The operating point's time (s).
    inputs : mapping of port name to array
        The operating point's inputs (units of the ports); B and D have one column per
        value, in this order.

    Returns
    -------
    tuple
        A (nx x nx, 1/s), B, C, D (rows: every output port of the block, in order) and
        ``"directional derivatives"`` or ``"finite differences"``. The FMU is left in its
        state before the call (see the module docstring).
    """
    point = _Point(block, t, inputs)
    fmu = point.fmu
    spec = fmu.model_description.modelExchange
    saved = None
    if getattr(spec, "canGetAndSetFMUstate", False) or getattr(spec, "canGetAndSetFMUState", False):
        with fmu.guard(f"fmi{fmu.fmi_major}GetFMUstate", t):
            saved = fmu.fmu.getFMUState()
    x0 = point.states()
    u_before = point.read_inputs()
    try:
        point.set_inputs(point.u0)
        vrs = point.scalar_state_vrs()
        if vrs is not None:
            A, B, C, D = point.directional_derivatives(vrs)
            method = "directional derivatives"
        else:
            A, B, C, D = point.finite_differences(x0)
            method = "finite differences"
    finally:
        if saved is not None:
            with fmu.guard(f"fmi{fmu.fmi_major}SetFMUstate", t):
                fmu.fmu.setFMUState(saved)
                fmu.fmu.freeFMUState(saved)
        else:
            point.set_states(x0)
            point.set_inputs(u_before)
    bad = [name for name, M in zip("ABCD", (A, B, C, D), strict=True) if not np.all(np.isfinite(M))]
    if bad:
        raise FMUError(
            f"FMU {block.model_identifier!r}: the {method} at t = {t:.9g} s gave non-finite "
            f"entries in {', '.join(bad)}"
        )
    return A, B, C, D, method


def discrete_jacobians(
    block: Any, t: float, h: float, inputs: Mapping[str, np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, str]:
    """``(A_d, B_d, C, D, method)``: :func:`continuous_jacobians` discretised with a zero
    order hold over the step h (s); the method ends in ``", ZOH"``."""
    A, B, C, D, method = continuous_jacobians(block, t, inputs)
    Ad, Bd = zoh(A, B, h)
    return Ad, Bd, C, D, f"{method}, ZOH"
