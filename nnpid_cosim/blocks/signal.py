"""Signal-routing and math blocks: gain, sum, saturation and a unit delay.

``Gain``, ``Sum`` and ``Saturation`` are memoryless with direct feedthrough. ``UnitDelay``
has a state and no feedthrough: it is the block that breaks an algebraic loop.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from ._util import as_vector, check_width, common_width
from .base import Block, Port

if TYPE_CHECKING:
    from .symbolic_step import SymbolicStep

__all__ = ["Gain", "Sum", "Saturation", "UnitDelay"]

ArrayLike = float | Sequence[float] | np.ndarray


class Gain(Block):
    """Multiply the input by a scalar, elementwise by a vector, or by a matrix.

    Parameters
    ----------
    k : float, sequence of float, or 2-D array
        Scalar gain (width from ``width``), elementwise gains (width = ``len(k)``), or a
        matrix ``K`` of shape (p, m): input width m, output width p.
    width : int, optional
        Port width for a scalar gain; default: the width of the signal connected to ``u``
        (inferred when the diagram is checked; 1 when nothing is connected).
    input_unit, output_unit : str
        Units of ``u`` and ``y`` (``output_unit`` defaults to ``input_unit``). Default
        ``""``: inherited from the wire, so a gain without units passes its input's unit
        through; give both to convert (``Gain(pi / 180, input_unit="deg",
        output_unit="rad")``). Where the two differ by a factor the unit checker knows
        (:data:`nnpid_cosim.diagram.units.UNIT_CONVERSIONS`: deg/rad, rpm, ms, mV, ...),
        every nonzero element of ``k`` must be that factor to 1e-12 relative, or the Gain
        is refused naming the factor (:class:`~nnpid_cosim.blocks.UnitConversion` needs
        none).

    Ports
    -----
    in ``u`` [m] (input_unit); out ``y`` [p] (output_unit).

    States: none (direct feedthrough). Maths: ``y = k * u`` (scalar or elementwise) or
    ``y = K @ u`` (matrix).
    """

    direct_feedthrough = True

    def __init__(
        self,
        k: ArrayLike | Sequence[Sequence[float]] = 1.0,
        *,
        width: int | None = None,
        input_unit: str = "",
        output_unit: str | None = None,
    ) -> None:
        K = np.array(k, dtype=float)
        if not np.all(np.isfinite(K)):
            raise ValueError(f"Gain k must be finite, got {k!r}")
        if K.ndim == 2:
            if width is not None and width != K.shape[1]:
                raise ValueError(f"Gain: width={width} but the matrix k has {K.shape[1]} columns")
            m, p = K.shape[1], K.shape[0]
            self._matrix = True
        elif K.ndim <= 1:
            if K.ndim == 1 and width is not None and width != K.size:
                raise ValueError(f"Gain: width={width} but k has {K.size} elements")
            m = p = K.size if K.ndim == 1 else check_width(width or 1, "Gain width")
            self._matrix = False
        else:
            raise ValueError(f"Gain k must be a scalar, a vector or a matrix, got shape {K.shape}")
        self._inferred_width = K.ndim == 0 and width is None
        self.k = K
        self.input_unit = input_unit
        self.output_unit = input_unit if output_unit is None else output_unit
        _check_conversion(K, self.input_unit, self.output_unit)
        self._set_width(m, p)

    def _set_width(self, m: int, p: int) -> None:
        self.input_ports = {"u": Port(m, self.input_unit, "input")}
        self.output_ports = {"y": Port(p, self.output_unit, "gain times input")}

    def infer_widths(self, widths: Mapping[str, int]) -> bool:
        """Take the width of the signal driving ``u`` (a scalar gain given no width);
        return whether the ports changed. Called by the diagram check."""
        w = widths.get("u")
        if not self._inferred_width or w is None or w == self.input_ports["u"].width:
            return False
        self._set_width(w, w)
        return True

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        u = inputs["u"]
        return {"y": self.k @ u if self._matrix else self.k * u}

    def jacobians(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> tuple:
        """``(A, B, C, D, "exact")`` with ``D = K`` (no state)."""
        m = self.input_ports["u"].width
        D = self.k if self._matrix else np.diag(np.broadcast_to(self.k, (m,)))
        return np.zeros((0, 0)), np.zeros((0, m)), np.zeros((D.shape[0], 0)), D, "exact"

    symbolic_methods = ("initialize", "outputs", "step")

    def symbolic_step(self, h: float, *, inline: bool = False) -> SymbolicStep:
        """The accelerated form: ``y = K u`` with the gain (scalar, elementwise or a matrix,
        column-major) as ``p``."""
        import casadi as ca

        from .symbolic_step import SymbolicStep

        K = np.asarray(self.k, dtype=float)
        m = self.input_ports["u"].width
        if self._matrix:
            rows, cols = K.shape

            def matrix_outputs(t, x, p, ins, tab):
                return {"y": ca.mtimes(ca.reshape(p, rows, cols), ins["u"])}

            return SymbolicStep(("Gain", "matrix", rows, cols), np.zeros(0),
                                K.ravel(order="F"), matrix_outputs)  # fmt: skip
        scalar = K.ndim == 0

        def outputs(t, x, p, ins, tab):
            return {"y": (p[0] if scalar else p) * ins["u"]}

        return SymbolicStep(("Gain", "scalar" if scalar else "elementwise", m), np.zeros(0),
                            K.reshape(-1), outputs)  # fmt: skip


#: Relative tolerance of a Gain's factor against the known conversion factor.
CONVERSION_RTOL = 1e-12


def _check_conversion(k: np.ndarray, input_unit: str, output_unit: str) -> None:
    """Refuse a Gain between two units of a known conversion whose ``k`` is not its factor.

    With ``c`` the factor of :data:`~nnpid_cosim.diagram.units.UNIT_CONVERSIONS` from
    ``input_unit`` to ``output_unit``, every nonzero element ``k_i`` must satisfy
    ``|k_i - c| <= 1e-12 |c|`` (a matrix may route elements: its zeros are left alone).
    """
    if not input_unit or not output_unit or input_unit == output_unit:
        return
    from .unit_table import conversion_factor

    c = conversion_factor(input_unit, output_unit)
    if c is None:
        return
    nonzero = k[k != 0.0]
    wrong = nonzero[np.abs(nonzero - c) > CONVERSION_RTOL * abs(c)]
    if nonzero.size and not wrong.size:
        return
    got = float(wrong[0]) if wrong.size else 0.0
    raise ValueError(
        f"Gain from {input_unit!r} to {output_unit!r} must carry the factor {c!r} "
        f"(1 {input_unit} = {c:.12g} {output_unit}), got k = {got!r}; write "
        f"Gain({c!r}, input_unit={input_unit!r}, output_unit={output_unit!r}) or "
        f"UnitConversion({input_unit!r}, {output_unit!r})"
    )


class Sum(Block):
    """Add and subtract inputs (Simulink's Sum block).

    Parameters
    ----------
    signs : str or sequence of {+1, -1}
        One sign per input, e.g. ``"+-"`` for ``y = u1 - u2``.
    width : int
        Width of every input and of the output.
    unit : str
        Unit of the signals; default ``""``: inherited from the wire.

    Ports
    -----
    in ``u1`` .. ``un`` [width] (unit); out ``y`` [width] (unit).

    States: none (direct feedthrough). Maths: ``y = sum_i s_i u_i``.
    """

    direct_feedthrough = True

    def __init__(self, signs: str | Sequence[int] = "++", *, width: int = 1, unit: str = ""):
        if isinstance(signs, str):
            if not signs or set(signs) - {"+", "-"}:
                raise ValueError(f"Sum signs must be a string of '+' and '-', got {signs!r}")
            values = [1.0 if c == "+" else -1.0 for c in signs]
        else:
            values = [float(s) for s in signs]
            if not values or any(s not in (1.0, -1.0) for s in values):
                raise ValueError(f"Sum signs must be +1 or -1, got {signs!r}")
        width = check_width(width, "Sum width")
        self.signs = tuple(values)
        self._names = tuple(f"u{i}" for i in range(1, len(values) + 1))
        self.input_ports = {n: Port(width, unit, f"input {n}") for n in self._names}
        self.output_ports = {"y": Port(width, unit, "signed sum of the inputs")}

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        y = 0.0
        for name, s in zip(self._names, self.signs, strict=True):
            y = y + inputs[name] if s > 0 else y - inputs[name]
        return {"y": y}

    def jacobians(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> tuple:
        """``(A, B, C, D, "exact")`` with ``D = [s_1 I, ..., s_n I]`` (no state)."""
        w = self.output_ports["y"].width
        D = np.hstack([s * np.eye(w) for s in self.signs])
        return np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((w, 0)), D, "exact"

    symbolic_methods = ("initialize", "outputs", "step")

    def symbolic_step(self, h: float, *, inline: bool = False) -> SymbolicStep:
        """The accelerated form: the signed sum of the inputs (the signs are structure)."""
        from .symbolic_step import SymbolicStep

        names, signs = self._names, self.signs

        def outputs(t, x, p, ins, tab):
            y = 0.0
            for name, s in zip(names, signs, strict=True):
                y = y + ins[name] if s > 0 else y - ins[name]
            return {"y": y}

        w = self.output_ports["y"].width
        return SymbolicStep(("Sum", signs, w), np.zeros(0), np.zeros(0), outputs)


class Saturation(Block):
    """Clip the input to ``[lower, upper]``.

    Parameters
    ----------
    lower, upper : float or sequence of float
        Limits (one per element, or scalars), ``lower <= upper``.
    width : int, optional
        Port width when both limits are scalars (default 1).
    unit : str
        Unit of the signals; default ``""``: inherited from the wire.

    Ports
    -----
    in ``u`` [width] (unit); out ``y`` [width] (unit).

    States: none (direct feedthrough). Maths: ``y = min(max(u, lower), upper)``; NaN stays
    NaN (the master reports it where it arrives).
    """

    direct_feedthrough = True

    def __init__(
        self,
        lower: ArrayLike = -1.0,
        upper: ArrayLike = 1.0,
        *,
        width: int | None = None,
        unit: str = "",
    ) -> None:
        w = common_width("Saturation", lower=lower, upper=upper)
        if width is not None:
            if w != 1 and w != width:
                raise ValueError(f"Saturation: width={width} but the limits have {w} elements")
            w = check_width(width, "Saturation width")
        self.lower = as_vector(lower, w, "Saturation lower")
        self.upper = as_vector(upper, w, "Saturation upper")
        if np.any(self.lower > self.upper):
            raise ValueError(
                f"Saturation needs lower <= upper, got lower={lower!r}, upper={upper!r}"
            )
        self.input_ports = {"u": Port(w, unit, "input")}
        self.output_ports = {"y": Port(w, unit, "clipped input")}

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        return {"y": np.minimum(np.maximum(inputs["u"], self.lower), self.upper)}

    symbolic_methods = ("initialize", "outputs", "step")

    def symbolic_step(self, h: float, *, inline: bool = False) -> SymbolicStep:
        """The accelerated form: ``min(max(u, lower), upper)``, ``p = [lower, upper]``."""
        import casadi as ca

        from .symbolic_step import SymbolicStep

        w = self.lower.size

        def outputs(t, x, p, ins, tab):
            return {"y": ca.fmin(ca.fmax(ins["u"], p[:w]), p[w:])}

        return SymbolicStep(("Saturation", w), np.zeros(0),
                            np.concatenate([self.lower, self.upper]), outputs)  # fmt: skip


class UnitDelay(Block):
    """Delay the input by one step (or one sample period): ``y_k = u_(k-1)``.

    Parameters
    ----------
    initial : float or sequence of float
        Output before the first update; its length sets the width unless ``width`` is given.
    width : int, optional
        Port width when ``initial`` is a scalar.
    sample_period : float, optional
        Delay length T (s), a multiple of the master's step; default: one step.
    unit : str
        Unit of the signals; default ``""``: inherited from the wire.

    Ports
    -----
    in ``u`` [width] (unit); out ``y`` [width] (unit).

    States: ``x`` [width], the held input. Maths: ``y(t_k) = x_k``, ``x_(k+1) = u(t_k)``,
    ``x_0 = initial``. No direct feedthrough.
    """

    direct_feedthrough = False

    def __init__(
        self,
        initial: ArrayLike = 0.0,
        *,
        width: int | None = None,
        sample_period: float | None = None,
        unit: str = "",
    ) -> None:
        w = None if np.ndim(initial) else check_width(width or 1, "UnitDelay width")
        self.initial = as_vector(initial, w, "UnitDelay initial")
        if width is not None and self.initial.size != width:
            raise ValueError(
                f"UnitDelay: width={width} but initial has {self.initial.size} elements"
            )
        self.sample_period = sample_period
        n = self.initial.size
        self.input_ports = {"u": Port(n, unit, "input")}
        self.output_ports = {"y": Port(n, unit, "input delayed by one sample")}
        self._x = self.initial.copy()

    def initialize(self, t0: float) -> None:
        self._x = self.initial.copy()

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        return {"y": self._x}

    def step(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> None:
        self._x = np.array(inputs["u"], dtype=float)

    def get_state(self) -> np.ndarray:
        """The held input x (a copy)."""
        return self._x.copy()

    def set_state(self, x: np.ndarray) -> None:
        """Set the held input x."""
        self._x = np.array(x, dtype=float).reshape(self.initial.shape)

    def jacobians(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> tuple:
        """``(0, I, I, 0, "exact")``: x+ = u, y = x."""
        n = self.initial.size
        return np.zeros((n, n)), np.eye(n), np.eye(n), np.zeros((n, n)), "exact"

    symbolic_methods = ("initialize", "outputs", "step")

    def symbolic_step(self, h: float, *, inline: bool = False) -> SymbolicStep:
        """The accelerated form: the state is the output, the next state the input."""
        from .symbolic_step import SymbolicStep

        n = self.initial.size
        return SymbolicStep(
            ("UnitDelay", n), np.array(self.get_state(), dtype=float), np.zeros(0),
            outputs=lambda t, x, p, ins, tab: {"y": x},
            update=lambda t, x, p, ins, tab: (ins["u"], None),
            set_state=self.set_state,
        )  # fmt: skip
