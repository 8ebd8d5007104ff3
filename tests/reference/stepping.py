"""The controller life cycle on a state dictionary, stepped by a numpy oracle.

:class:`ReferenceStepping` is mixed in before a package controller class (see
:func:`reference.reference_class`); the class it makes supplies ``_compute(state, r, y) ->
(u, new_state)``, the pure numpy sample step that must not modify ``state``, and
``_diagnostic_arrays(state)``. The block contract is the package's: ``outputs`` is pure and
caches the pending state, ``step`` commits it (recomputing it for other inputs).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from nnpid_cosim.constants import N_JOINTS

__all__ = ["ReferenceStepping"]


def _vec(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (N_JOINTS,):
        raise ValueError(f"{name} must have {N_JOINTS} entries (one per joint), got {arr.shape}")
    return arr


class ReferenceStepping:
    """The numpy life cycle of a joint controller (see the module docstring)."""

    #: the oracle runs in the Python master only
    def has_symbolic_step(self) -> bool:
        return False

    # -- state -----------------------------------------------------------------------------
    @property
    def state(self) -> Mapping[str, np.ndarray]:
        """The committed state by name: a dict that a sample replaces, never modifies."""
        return self._state

    @state.setter
    def state(self, value: Mapping[str, np.ndarray]) -> None:
        self._state = {k: np.asarray(v, dtype=float) for k, v in value.items()}

    def initialize(self, t0: float = 0.0) -> None:
        self.backend = "reference"
        self.state = self.initial_state()
        self._pending = None
        self._last = None

    def __getstate__(self) -> dict:
        return self.__dict__.copy()

    def __setstate__(self, d: dict) -> None:
        self.__dict__.update(d)

    # -- the block life cycle --------------------------------------------------------------
    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        if inputs is None:
            raise ValueError(f"{type(self).__name__} has direct feedthrough and needs inputs")
        r = _vec(inputs["r"], "input r")
        y = _vec(inputs["y"], "input y")
        u, new = self._compute(self._state, r, y)
        self._pending = (t, r, y, u, new)
        self._last = new
        return {"u": u.copy()}

    def step(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> None:
        pend = self._pending
        r = _vec(inputs["r"], "input r")
        y = _vec(inputs["y"], "input y")
        if (
            pend is not None
            and pend[0] == t
            and np.array_equal(pend[1], r)
            and np.array_equal(pend[2], y)
        ):
            new = pend[4]
        else:
            _, new = self._compute(self._state, r, y)
        self._state = new
        self._last = new
        self._pending = None

    def step_control(self, r, y) -> np.ndarray:
        u, new = self._compute(self._state, _vec(r, "r"), _vec(y, "y"))
        self._state = new
        self._last = new
        self._pending = None
        return u

    # -- diagnostics -----------------------------------------------------------------------
    @property
    def diagnostic_names(self) -> tuple[str, ...]:
        arrays = self._diagnostic_arrays(self.initial_state())
        return tuple(f"{k}[{j + 1}]" for k in arrays for j in range(N_JOINTS))

    @property
    def diagnostics(self) -> dict[str, float]:
        names = self.diagnostic_names
        if self._last is None:
            return dict.fromkeys(names, float("nan"))
        arrays = self._diagnostic_arrays(self._last)
        values = np.concatenate([np.asarray(v, dtype=float) for v in arrays.values()])
        return dict(zip(names, values.tolist(), strict=True))

    @property
    def diagnostics_array(self) -> np.ndarray:
        return np.array(list(self.diagnostics.values()))

    # -- python-control bridge -------------------------------------------------------------
    def _iosys_stepper(self):
        """(x, r, y) -> (x_next, u) on a packed state, without touching the block."""

        def packed_step(x: np.ndarray, r: np.ndarray, y: np.ndarray):
            u, new = self._compute(self.unpack_state(x), r, y)
            return self.pack_state(new), u

        return packed_step
