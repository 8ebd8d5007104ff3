"""A linear time-invariant plant from python-control, stepped exactly.

A continuous-time system is discretised with ``control.c2d(sys, h, "zoh")`` for the step
``h`` the block is called with (cached per ``h``): with the input held over the step, as the
master holds it, this is the exact solution, not an approximation. A discrete-time system is
a sampled block with ``sample_period = sys.dt``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..element_names import split_element
from .base import Block, Port

if TYPE_CHECKING:  # python-control is imported where a LinearPlant is made (a slow import)
    import control

    from .symbolic_step import SymbolicStep

__all__ = ["LinearPlant"]


def _groups(labels: list[str], default: str, width: int) -> list[tuple[str, int]]:
    """``[(name, width)]`` of python-control's signal names in contiguous named groups
    (``u[1]..u[4], tau_d[1]..tau_d[4]`` -> ``[("u", 4), ("tau_d", 4)]``); ``[(default,
    width)]`` for its default names (``u[0]``, ...), unnamed or non-contiguous groups."""
    if len(labels) != width:
        return [(default, width)]
    runs: list[list] = []
    for label in labels:
        name, index = split_element(label)
        if runs and runs[-1][0] == name and index is not None:
            runs[-1][1] += 1
        else:
            runs.append([name, 1])
    names = [r[0] for r in runs]
    valid = all(re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", n) for n in names)
    if len(set(names)) != len(names) or not valid or (len(runs) == 1 and names[0] in "uy"):
        return [(default, width)]
    return [(n, w) for n, w in runs]


class LinearPlant(Block):
    """An LTI plant ``x' = A x + B u, y = C x + D u`` (or its discrete-time form).

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        The plant. Continuous (``dt = 0``): discretised exactly (zero-order hold) with
        ``control.c2d`` at the master's step. Discrete (``dt > 0``): updated every ``dt``
        seconds (a sampled block; ``dt`` must be a multiple of the master's step).
        ``dt = True`` (unspecified): updated every master step.
    x0 : sequence of float, optional
        Initial state (in the coordinates of ``control.ss(sys)``); default zeros.
    input_unit, output_unit, state_unit : str
        Units of ``u``, ``y`` and ``x`` for the documentation and plots (of every input and
        output group without its own unit in ``units``).
    units : mapping of str to str, optional
        Units of single ports by name: the named groups (``{"u": "V", "tau_d": "N m",
        "q": "rad"}``).

    Ports
    -----
    in ``u`` [m] (input_unit). out ``y`` [p] (output_unit), ``x`` [n] (state_unit).

    Named groups: a system whose inputs (outputs) python-control names in groups
    (``inputs=["u[1]", ..., "u[4]", "tau_d[1]", ..., "tau_d[4]"]``) gets one input
    (output) port per group instead, in the system's order (``u`` [4] and ``tau_d`` [4]),
    each with its unit from ``units``. python-control's default names (``u[0]``, ``y[0]``,
    ...) and names that are not contiguous groups give the single ports ``u`` and ``y``.

    States: ``x`` [n]. Maths: ``y_k = C x_k + D u_k``; ``x_(k+1) = Ad x_k + Bd u_k`` with
    ``Ad = expm(A h)``, ``Bd = int_0^h expm(A s) ds B`` for a continuous system. Direct
    feedthrough exactly when ``D != 0``.
    """

    def __init__(
        self,
        sys: control.StateSpace | control.TransferFunction,
        *,
        x0: Sequence[float] | None = None,
        input_unit: str = "1",
        output_unit: str = "1",
        state_unit: str = "1",
        units: Mapping[str, str] | None = None,
    ) -> None:
        import control

        if not isinstance(sys, (control.StateSpace, control.TransferFunction)):
            raise TypeError(
                f"LinearPlant needs a control.StateSpace or control.TransferFunction, got "
                f"{type(sys).__name__}"
            )
        ss = control.ss(sys)
        self.sys = ss
        A, B, C, D = (np.asarray(M, dtype=float) for M in (ss.A, ss.B, ss.C, ss.D))
        self._A, self._B, self._C, self._D = A, B, C, D
        n, m, p = A.shape[0], B.shape[1], C.shape[0]
        self.x0 = np.zeros(n) if x0 is None else np.array(x0, dtype=float).reshape(-1)
        if self.x0.shape != (n,):
            raise ValueError(f"LinearPlant x0 must have {n} elements, got {len(self.x0)}")
        dt = ss.dt
        self.continuous = dt == 0 or dt is None
        self.sample_period = float(dt) if (not self.continuous and dt is not True) else None
        self.direct_feedthrough = bool(np.any(D != 0))
        self.input_groups = _groups(list(getattr(ss, "input_labels", [])), "u", m)
        self.output_groups = _groups(list(getattr(ss, "output_labels", [])), "y", p)
        units = dict(units or {})
        names = [g for g, _ in self.input_groups + self.output_groups]
        unknown = sorted(set(units) - set(names) - {"x"})
        if unknown:
            raise ValueError(f"LinearPlant units given for unknown ports {unknown}; ports: "
                             + ", ".join([*names, "x"]))  # fmt: skip
        if "x" in [g for g, _ in self.output_groups]:
            raise ValueError("LinearPlant: an output group named 'x' would hide the state port x")
        grouped = len(self.input_groups) > 1 or len(self.output_groups) > 1
        what = (
            (lambda kind, g: f"plant {kind} {g}") if grouped else (lambda kind, g: f"plant {kind}")
        )
        self.input_ports = {g: Port(w, units.get(g, input_unit), what("input", g))
                            for g, w in self.input_groups}  # fmt: skip
        self.output_ports = {g: Port(w, units.get(g, output_unit), what("output", g))
                             for g, w in self.output_groups}  # fmt: skip
        self.output_ports["x"] = Port(n, units.get("x", state_unit), "plant state")
        self._in_names = [g for g, _ in self.input_groups]
        edges = np.cumsum([0] + [w for _, w in self.output_groups])
        pairs = zip(self.output_groups, edges[:-1], edges[1:], strict=True)
        self._out_slices = [(g, int(a), int(b)) for (g, _), a, b in pairs]
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._x = self.x0.copy()

    @classmethod
    def from_data(
        cls,
        A: Sequence[Sequence[float]] | None = None,
        B: Sequence[Sequence[float]] | None = None,
        C: Sequence[Sequence[float]] | None = None,
        D: Sequence[Sequence[float]] | float | None = None,
        num: Sequence[float] | None = None,
        den: Sequence[float] | None = None,
        dt: float = 0.0,
        x0: Sequence[float] | None = None,
        input_unit: str = "1",
        output_unit: str = "1",
        state_unit: str = "1",
        inputs: Mapping[str, int] | None = None,
        outputs: Mapping[str, int] | None = None,
        units: Mapping[str, str] | None = None,
    ) -> LinearPlant:
        """Build from plain numbers (a diagram file): matrices ``A, B, C[, D]`` or a SISO
        transfer function ``num, den`` (coefficients in descending powers); ``dt`` 0 for
        continuous time. ``inputs``/``outputs`` (``{name: width}``, in order) name groups of
        the inputs/outputs (one port each), ``units`` their units."""
        import control

        given_ss = any(M is not None for M in (A, B, C))
        given_tf = num is not None or den is not None
        if given_ss == given_tf:
            raise ValueError(
                "LinearPlant: give either the matrices A, B, C (and optionally D) or the "
                "transfer function num, den"
            )
        if given_ss:
            if A is None or B is None or C is None:
                raise ValueError("LinearPlant: A, B and C are all needed (D defaults to 0)")
            A_ = np.atleast_2d(np.array(A, dtype=float))
            C_ = np.atleast_2d(np.array(C, dtype=float))
            B_ = np.array(B, dtype=float).reshape(A_.shape[0], -1)
            D_ = np.zeros((C_.shape[0], B_.shape[1])) if D is None else D
            labels = {
                key: [f"{g}[{i}]" for g, w in groups.items() for i in range(1, int(w) + 1)]
                for key, groups in (("inputs", inputs), ("outputs", outputs)) if groups
            }  # fmt: skip
            sys = control.ss(A_, B_, C_, D_, dt, **labels)
        else:
            if num is None or den is None:
                raise ValueError("LinearPlant: num and den are both needed")
            sys = control.tf(num, den, dt)
        return cls(
            sys, x0=x0, input_unit=input_unit, output_unit=output_unit, state_unit=state_unit,
            units=units,
        )  # fmt: skip

    def diagram_spec(self) -> tuple[str, dict]:
        """``("LinearPlant", parameters of from_data)``: the matrices, exactly (for
        ``Diagram.to_toml``)."""
        first_in, first_out = self._in_names[0], self._out_slices[0][0]
        ports = (self.input_ports[first_in], self.output_ports[first_out], self.output_ports["x"])
        dt = self.sys.dt
        return "LinearPlant", {
            "A": self._A.tolist(),
            "B": self._B.tolist(),
            "C": self._C.tolist(),
            "D": self._D.tolist(),
            "dt": 0.0 if self.continuous else float(dt) if dt is not True else dt,
            "x0": self.x0.tolist(),
            "input_unit": ports[0].unit,
            "output_unit": ports[1].unit,
            "state_unit": ports[2].unit,
            **self._group_spec(),
        }

    def _group_spec(self) -> dict:
        """``inputs``, ``outputs`` (``{name: width}``) and ``units`` of the named groups for
        :meth:`from_data`; empty for the single ports ``u`` and ``y``."""
        spec: dict = {}
        if self._in_names != ["u"]:
            spec["inputs"] = dict(self.input_groups)
        if [g for g, _ in self.output_groups] != ["y"]:
            spec["outputs"] = dict(self.output_groups)
        if spec:
            spec["units"] = {
                g: p.unit for g, p in {**self.input_ports, **self.output_ports}.items()
            }
        return spec

    def get_state(self) -> np.ndarray:
        """The state x (a copy)."""
        return self._x.copy()

    def set_state(self, x: np.ndarray) -> None:
        """Set the state x."""
        self._x = np.array(x, dtype=float).reshape(self.x0.shape)

    def jacobians(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> tuple:
        """``(Ad, Bd, C, D, "exact")`` of one step ``h`` (s): the ZOH matrices themselves."""
        Ad, Bd = self.discretized(h)
        return (
            Ad,
            Bd,
            np.vstack([self._C, np.eye(self._A.shape[0])]),
            np.vstack([self._D, np.zeros((self._A.shape[0], self._B.shape[1]))]),
            "exact",
        )

    def discretized(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(Ad, Bd)`` for the step ``h`` (s): ``control.c2d(sys, h, "zoh")``."""
        if not self.continuous:
            return self._A, self._B
        try:
            return self._cache[h]
        except KeyError:
            import control

            sysd = control.c2d(self.sys, h, "zoh")
            pair = (np.asarray(sysd.A, dtype=float), np.asarray(sysd.B, dtype=float))
            self._cache[h] = pair
            return pair

    def initialize(self, t0: float) -> None:
        self._x = self.x0.copy()

    def _u(self, inputs: Mapping[str, np.ndarray]) -> np.ndarray:
        names = self._in_names
        return inputs[names[0]] if len(names) == 1 else np.concatenate([inputs[g] for g in names])

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        y = self._C @ self._x
        if self.direct_feedthrough and inputs is not None:
            y = y + self._D @ self._u(inputs)
        out = {g: y[a:b] for g, a, b in self._out_slices}
        out["x"] = self._x
        return out

    def step(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> None:
        Ad, Bd = self.discretized(h)
        self._x = Ad @ self._x + Bd @ self._u(inputs)

    symbolic_methods = ("initialize", "outputs", "step", "discretized")

    def symbolic_step(self, h: float, *, inline: bool = False) -> SymbolicStep:
        """The accelerated form: ``x+ = Ad x + Bd u``, ``y = C x + D u`` with the matrices
        of :meth:`discretized` (column-major) as ``p`` and the named port groups as
        structure."""
        import casadi as ca

        from .symbolic_step import SymbolicStep

        Ad, Bd = self.discretized(h)
        C, D = self._C, self._D
        n, m, q = Ad.shape[0], Bd.shape[1], C.shape[0]
        feedthrough = bool(self.direct_feedthrough)
        shapes = [M.shape for M in (Ad, Bd, C, D)]
        p = np.concatenate([M.ravel(order="F") for M in (Ad, Bd, C, D)])

        def unpack(p):
            out, i = [], 0
            for r, c in shapes:
                out.append(ca.reshape(p[i : i + r * c], r, c))
                i += r * c
            return out

        in_groups, out_groups = tuple(self.input_groups), tuple(self.output_groups)

        def u_of(ins):
            return ins[in_groups[0][0]] if len(in_groups) == 1 else ca.vertcat(
                *[ins[g] for g, _ in in_groups])  # fmt: skip

        def outputs(t, x, p, ins, tab):
            _, _, Cs, Ds = unpack(p)
            y = ca.mtimes(Cs, x)
            if feedthrough:
                y = y + ca.mtimes(Ds, u_of(ins))
            out, i = {}, 0
            for g, w in out_groups:
                out[g] = y if len(out_groups) == 1 else y[i : i + w]
                i += w
            out["x"] = x
            return out

        def update(t, x, p, ins, tab):
            As, Bs, _, _ = unpack(p)
            return ca.mtimes(As, x) + ca.mtimes(Bs, u_of(ins)), None

        key = ("LinearPlant", n, m, q, feedthrough, in_groups, out_groups)
        return SymbolicStep(key, self.get_state(), p, outputs, update,
                            set_state=self.set_state)  # fmt: skip
