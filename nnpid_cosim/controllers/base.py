"""Block plumbing shared by every joint controller.

:class:`JointController` turns a pure control law -- ``_compute(state, r, y) -> (u, new_state)``
on a dictionary of float arrays -- into

* a co-simulation block (:class:`~nnpid_cosim.blocks.base.Block`) with input ports ``r`` and
  ``y`` (4 joint angles, rad), output port ``u`` (4 drive commands, V), direct feedthrough and
  ``sample_period = Ts``. ``outputs`` computes the pending state without committing it; ``step``
  commits it (the purity rule of the block contract);
* a plain stepper, :meth:`JointController.step_control`, for loops outside the master;
* a discrete-time ``control.NonlinearIOSystem`` (:meth:`JointController.as_iosys`) whose
  state vector is the packed controller state.

Every controller runs one independent controller per joint, vectorised over the joints. A
controller's only randomness is drawn in :meth:`JointController.initialize` from
``numpy.random.default_rng(seed)``, so a run is a pure function of its seed.
"""

from __future__ import annotations

from collections.abc import Mapping

import control
import numpy as np
from numpy.typing import ArrayLike

from nnpid_cosim.blocks.base import Block, Port

__all__ = ["JointController", "N_JOINTS", "DEFAULT_TS", "DEFAULT_U_MAX"]

#: number of joints of the benchmark arm
N_JOINTS = 4
#: control period (s)
DEFAULT_TS = 1e-3
#: drive-command limit (V); commands are saturated to [-DEFAULT_U_MAX, DEFAULT_U_MAX]
DEFAULT_U_MAX = 5.0


def _vec(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (N_JOINTS,):
        raise ValueError(f"{name} must have {N_JOINTS} entries (one per joint), got {arr.shape}")
    return arr


class JointController(Block):
    """Base class: a per-joint discrete controller as a block, a stepper and an iosys.

    Parameters
    ----------
    ts : float
        Control period Ts (s), also the block's ``sample_period``. Default 1e-3.
    u_max : float
        Saturation of the drive command (V). Default 5.
    seed : int or None
        Seed of the ``numpy.random.Generator`` that draws the initial state (random initial
        weights); unused by deterministic initialisations.

    Notes
    -----
    Subclasses implement ``_initial_state(rng) -> dict[str, ndarray]`` (float arrays only) and
    the pure law ``_compute(state, r, y) -> (u, new_state)`` that must not modify ``state``.
    """

    input_ports = {
        "r": Port(N_JOINTS, "rad", "reference joint angles"),
        "y": Port(N_JOINTS, "rad", "measured joint angles"),
    }
    output_ports = {"u": Port(N_JOINTS, "V", "drive commands, saturated to +-u_max")}
    direct_feedthrough = True

    def __init__(
        self, ts: float = DEFAULT_TS, u_max: float = DEFAULT_U_MAX, seed: int | None = None
    ) -> None:
        if not np.isfinite(ts) or ts <= 0:
            raise ValueError(f"ts must be a positive sample period in s, got {ts!r}")
        if not np.isfinite(u_max) or u_max <= 0:
            raise ValueError(f"u_max must be a positive voltage in V, got {u_max!r}")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
            raise ValueError(f"seed must be an int or None, got {seed!r}")
        self.ts = float(ts)
        self.u_max = float(u_max)
        self.seed = seed
        self.sample_period = self.ts
        self.state: dict[str, np.ndarray] = {}
        self._pending = None
        self.initialize(0.0)

    # -- to be provided by subclasses ----------------------------------------------------
    def _initial_state(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def _compute(
        self, state: Mapping[str, np.ndarray], r: np.ndarray, y: np.ndarray
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        raise NotImplementedError

    # -- block life cycle ------------------------------------------------------------------
    def initial_state(self) -> dict[str, np.ndarray]:
        """A fresh initial state (the same for the same seed)."""
        state = self._initial_state(np.random.default_rng(self.seed))
        return {k: np.array(v, dtype=float) for k, v in state.items()}

    def initialize(self, t0: float = 0.0) -> None:
        """Reset the controller to its initial state (re-drawn from ``seed``)."""
        self.state = self.initial_state()
        self._pending = None

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        """Drive commands ``u`` (V) for references ``r`` and measurements ``y`` (rad) at ``t``.

        Pure: the new state is cached and committed by :meth:`step`.
        """
        if inputs is None:
            raise ValueError(f"{type(self).__name__} has direct feedthrough and needs inputs")
        r = _vec(inputs["r"], "input r")
        y = _vec(inputs["y"], "input y")
        u, new = self._compute(self.state, r, y)
        self._pending = (t, r, y, u, new)
        return {"u": u.copy()}

    def step(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> None:
        """Commit the state computed for the inputs at ``t`` (recomputed if not cached)."""
        r = _vec(inputs["r"], "input r")
        y = _vec(inputs["y"], "input y")
        pend = self._pending
        if (
            pend is not None
            and pend[0] == t
            and np.array_equal(pend[1], r)
            and np.array_equal(pend[2], y)
        ):
            new = pend[4]
        else:
            _, new = self._compute(self.state, r, y)
        self.state = new
        self._pending = None

    def step_control(self, r: ArrayLike, y: ArrayLike) -> np.ndarray:
        """Compute the command for ``r``, ``y`` (rad, 4 each) and commit the state; return u (V)."""
        u, new = self._compute(self.state, _vec(r, "r"), _vec(y, "y"))
        self.state = new
        self._pending = None
        return u

    # -- python-control bridge -------------------------------------------------------------
    def _layout(self) -> list[tuple[str, tuple[int, ...]]]:
        return [(k, np.shape(v)) for k, v in self.initial_state().items()]

    def pack_state(self, state: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """The state (default: the current one) as one flat float vector."""
        state = self.state if state is None else state
        return np.concatenate([np.ravel(state[k]) for k, _ in self._layout()])

    def unpack_state(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Inverse of :meth:`pack_state`."""
        out, i = {}, 0
        for k, shape in self._layout():
            size = int(np.prod(shape))
            out[k] = np.asarray(x[i : i + size], dtype=float).reshape(shape).copy()
            i += size
        return out

    def as_iosys(self, name: str | None = None) -> control.NonlinearIOSystem:
        """This controller as a discrete-time ``control.NonlinearIOSystem`` (dt = Ts).

        Inputs ``r[0]..r[3]``, ``y[0]..y[3]`` (rad), outputs ``u[0]..u[3]`` (V), states the
        packed controller state; its initial value is :meth:`iosys_x0` (also stored as the
        attribute ``x0`` of the returned system). The law is the same function the block
        uses, so both give the same trajectory.
        """
        layout = self._layout()
        x0 = self.pack_state(self.initial_state())
        sizes = [(k, shape, int(np.prod(shape))) for k, shape in layout]

        def unpack(x):
            out, i = {}, 0
            for k, shape, size in sizes:
                out[k] = np.asarray(x[i : i + size], dtype=float).reshape(shape)
                i += size
            return out

        def pack(state):
            return np.concatenate([np.ravel(state[k]) for k, _, _ in sizes])

        def updfcn(t, x, uin, params):
            uin = np.asarray(uin, dtype=float)
            _, new = self._compute(unpack(x), uin[:N_JOINTS], uin[N_JOINTS:])
            return pack(new)

        def outfcn(t, x, uin, params):
            uin = np.asarray(uin, dtype=float)
            u, _ = self._compute(unpack(x), uin[:N_JOINTS], uin[N_JOINTS:])
            return u

        sys = control.NonlinearIOSystem(
            updfcn,
            outfcn,
            inputs=[f"r[{j}]" for j in range(N_JOINTS)] + [f"y[{j}]" for j in range(N_JOINTS)],
            outputs=[f"u[{j}]" for j in range(N_JOINTS)],
            states=len(x0),
            dt=self.ts,
            name=name or type(self).__name__.lower(),
        )
        sys.x0 = x0
        return sys

    def iosys_x0(self) -> np.ndarray:
        """Initial state vector of :meth:`as_iosys`."""
        return self.pack_state(self.initial_state())
