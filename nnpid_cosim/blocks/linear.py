"""A linear time-invariant plant from python-control, stepped exactly.

A continuous-time system is discretised with ``control.c2d(sys, h, "zoh")`` for the step
``h`` the block is called with (cached per ``h``): with the input held over the step, as the
master holds it, this is the exact solution, not an approximation. A discrete-time system is
a sampled block with ``sample_period = sys.dt``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import control

from .base import Block, Port

__all__ = ["LinearPlant"]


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
        Units of ``u``, ``y`` and ``x`` for the documentation and plots.

    Ports
    -----
    in ``u`` [m] (input_unit). out ``y`` [p] (output_unit), ``x`` [n] (state_unit).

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
    ) -> None:
        import control  # imported when used: python-control's import costs ~0.5 s of start-up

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
        self.input_ports = {"u": Port(m, input_unit, "plant input")}
        self.output_ports = {
            "y": Port(p, output_unit, "plant output"),
            "x": Port(n, state_unit, "plant state"),
        }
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
    ) -> LinearPlant:
        """Build from plain numbers (a diagram file): matrices ``A, B, C[, D]`` or a SISO
        transfer function ``num, den`` (coefficients in descending powers); ``dt`` 0 for
        continuous time."""
        given_ss = any(M is not None for M in (A, B, C))
        given_tf = num is not None or den is not None
        if given_ss == given_tf:
            raise ValueError(
                "LinearPlant: give either the matrices A, B, C (and optionally D) or the "
                "transfer function num, den"
            )
        import control

        if given_ss:
            if A is None or B is None or C is None:
                raise ValueError("LinearPlant: A, B and C are all needed (D defaults to 0)")
            A_ = np.atleast_2d(np.array(A, dtype=float))
            C_ = np.atleast_2d(np.array(C, dtype=float))
            B_ = np.array(B, dtype=float).reshape(A_.shape[0], -1)
            D_ = np.zeros((C_.shape[0], B_.shape[1])) if D is None else D
            sys = control.ss(A_, B_, C_, D_, dt)
        else:
            if num is None or den is None:
                raise ValueError("LinearPlant: num and den are both needed")
            sys = control.tf(num, den, dt)
        return cls(
            sys, x0=x0, input_unit=input_unit, output_unit=output_unit, state_unit=state_unit
        )

    def diagram_spec(self) -> tuple[str, dict]:
        """``("LinearPlant", parameters of from_data)``: the matrices, exactly (for
        ``Diagram.to_toml``)."""
        ports = (self.input_ports["u"], self.output_ports["y"], self.output_ports["x"])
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
        }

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

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        y = self._C @ self._x
        if self.direct_feedthrough:
            y = y + self._D @ inputs["u"]
        return {"y": y, "x": self._x}

    def step(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> None:
        Ad, Bd = self.discretized(h)
        self._x = Ad @ self._x + Bd @ inputs["u"]
