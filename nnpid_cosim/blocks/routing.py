"""Signal routing: ``Mux``, ``Demux`` and ``Selector`` (Simulink's blocks of those names).

All three are memoryless with direct feedthrough, pass their input's unit through (ports
``""``: inherited from the wire, so the inputs of a Mux must share one unit), and carry
their own symbolic form (:meth:`symbolic_step`), so they run in accelerated mode. Element
indices are 1-based, as the port names ``u1``, ``y2`` and the result's ``"arm.q[2]"``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ._util import check_width
from .base import Block, Port

__all__ = ["Mux", "Demux", "Selector"]


def _widths(widths: int | Sequence[int], name: str) -> list[int]:
    """``widths`` as a list: an int n is n scalar signals; a list gives each width."""
    if isinstance(widths, (int, np.integer)) and not isinstance(widths, bool):
        return [1] * check_width(widths, f"{name} inputs")
    if isinstance(widths, (str, bytes)) or not isinstance(widths, Sequence) or not widths:
        raise ValueError(
            f"{name} widths must be an int >= 1 or a list of ints >= 1, got {widths!r}"
        )
    return [check_width(w, f"{name} width") for w in widths]


def _symbolic(key: tuple, outputs: Any) -> Any:
    from .symbolic_step import SymbolicStep

    return SymbolicStep(key, np.zeros(0), np.zeros(0), outputs)


class Mux(Block):
    """Stack several signals into one vector: ``y = [u1; u2; ...]``.

    Parameters
    ----------
    widths : int or sequence of int
        The number of scalar inputs, or the width of each input (``[4, 1]``: ``u1`` [4],
        ``u2`` [1]).
    unit : str
        Unit of every input and of the output; default ``""``: inherited from the wire.

    Ports
    -----
    in ``u1`` .. ``un`` [widths[i]] (unit); out ``y`` [sum(widths)] (unit).
    """

    direct_feedthrough = True

    def __init__(self, widths: int | Sequence[int] = 2, *, unit: str = "") -> None:
        self.widths = _widths(widths, "Mux")
        self.input_ports = {f"u{i}": Port(w, unit, f"input {i}") for i, w in
                            enumerate(self.widths, start=1)}  # fmt: skip
        self.output_ports = {"y": Port(sum(self.widths), unit, "the inputs stacked")}
        self._names = list(self.input_ports)

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        assert inputs is not None  # direct feedthrough: the master always passes them
        return {"y": np.concatenate([inputs[n] for n in self._names])}

    def jacobians(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> tuple:
        """``(A, B, C, D, "exact")``: D is the identity (no state)."""
        n = sum(self.widths)
        return np.zeros((0, 0)), np.zeros((0, n)), np.zeros((n, 0)), np.eye(n), "exact"

    def symbolic_step(self, h: float, *, inline: bool = False) -> Any:
        """The accelerated form: ``y = vertcat(u1, ..., un)``."""
        import casadi as ca

        names = self._names
        return _symbolic(
            ("Mux", tuple(self.widths)),
            lambda t, x, p, ins, tab: {"y": ca.vertcat(*[ins[n] for n in names])},
        )


class Demux(Block):
    """Split a vector into several signals: ``y1 = u[1..w1]``, ``y2`` the next ``w2``, ...

    Parameters
    ----------
    widths : int or sequence of int
        The number of scalar outputs, or the width of each output.
    unit : str
        Unit of the input and of every output; default ``""``: inherited from the wire.

    Ports
    -----
    in ``u`` [sum(widths)] (unit); out ``y1`` .. ``yn`` [widths[i]] (unit).
    """

    direct_feedthrough = True

    def __init__(self, widths: int | Sequence[int] = 2, *, unit: str = "") -> None:
        self.widths = _widths(widths, "Demux")
        self.input_ports = {"u": Port(sum(self.widths), unit, "the vector to split")}
        self.output_ports = {f"y{i}": Port(w, unit, f"part {i}") for i, w in
                             enumerate(self.widths, start=1)}  # fmt: skip
        edges = np.cumsum([0, *self.widths])
        self._slices = [(f"y{i}", int(lo), int(hi)) for i, (lo, hi) in
                        enumerate(zip(edges[:-1], edges[1:], strict=True), start=1)]  # fmt: skip

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        assert inputs is not None  # direct feedthrough: the master always passes them
        u = inputs["u"]
        return {name: u[lo:hi] for name, lo, hi in self._slices}

    def jacobians(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> tuple:
        """``(A, B, C, D, "exact")``: D is the identity, the outputs stacked in port order."""
        n = sum(self.widths)
        return np.zeros((0, 0)), np.zeros((0, n)), np.zeros((n, 0)), np.eye(n), "exact"

    def symbolic_step(self, h: float, *, inline: bool = False) -> Any:
        """The accelerated form: each output a slice of ``u``."""
        slices = self._slices
        return _symbolic(
            ("Demux", tuple(self.widths)),
            lambda t, x, p, ins, tab: {n: ins["u"][lo:hi] for n, lo, hi in slices},
        )


class Selector(Block):
    """Pick elements of a vector: ``y = [u[i1], u[i2], ...]`` (1-based indices).

    Parameters
    ----------
    indices : int or sequence of int
        The 1-based element(s) to pick, in the output's order; repeats allowed.
    width : int, optional
        Width of ``u``; default: the width of the signal connected to it (inferred when the
        diagram is checked). An index beyond it is refused by the check, by name.
    unit : str
        Unit of the input and output; default ``""``: inherited from the wire.

    Ports
    -----
    in ``u`` [width] (unit); out ``y`` [len(indices)] (unit).
    """

    direct_feedthrough = True

    def __init__(
        self, indices: int | Sequence[int], *, width: int | None = None, unit: str = ""
    ) -> None:
        picked = [indices] if isinstance(indices, (int, np.integer)) else indices
        if isinstance(picked, (str, bytes)) or not isinstance(picked, Sequence) or not picked:
            raise ValueError(f"Selector indices must be 1-based ints, got {indices!r}")
        for i in picked:
            if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or i < 1:
                raise ValueError(
                    f"Selector indices are 1-based (the first element is 1), got {indices!r}"
                )
        self.indices = [int(i) for i in picked]
        self.unit = unit
        self._inferred = width is None
        self._set_width(max(self.indices) if width is None else check_width(width, "width"))

    def _set_width(self, width: int) -> None:
        if max(self.indices) > width:
            raise ValueError(
                f"Selector index {max(self.indices)} is beyond the input's {width} elements "
                f"(indices are 1-based: 1..{width})"
            )
        self.input_ports = {"u": Port(width, self.unit, "the vector")}
        self.output_ports = {"y": Port(len(self.indices), self.unit, "the picked elements")}
        self._rows = np.array(self.indices) - 1

    def infer_widths(self, widths: Mapping[str, int]) -> bool:
        """Take the width of the signal driving ``u``; return whether the ports changed."""
        w = widths.get("u")
        if not self._inferred or w is None or w == self.input_ports["u"].width:
            return False
        if max(self.indices) > w:  # left as it is: the check reports the width mismatch
            return False
        self._set_width(w)
        return True

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        assert inputs is not None  # direct feedthrough: the master always passes them
        return {"y": inputs["u"][self._rows]}

    def jacobians(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> tuple:
        """``(A, B, C, D, "exact")``: D has one 1 per output row, at the picked column."""
        m = self.input_ports["u"].width
        D = np.zeros((len(self.indices), m))
        D[np.arange(len(self.indices)), self._rows] = 1.0
        return np.zeros((0, 0)), np.zeros((0, m)), np.zeros((D.shape[0], 0)), D, "exact"

    def symbolic_step(self, h: float, *, inline: bool = False) -> Any:
        """The accelerated form: the picked rows of ``u``."""
        import casadi as ca

        rows = self._rows.tolist()
        m = self.input_ports["u"].width
        return _symbolic(
            ("Selector", tuple(rows), m),
            lambda t, x, p, ins, tab: {"y": ca.vertcat(*[ins["u"][r] for r in rows])},
        )
