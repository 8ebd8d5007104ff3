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

Backends: ``backend="compiled"`` (the default) runs the controller's CasADi law
(:mod:`~nnpid_cosim.controllers.laws`) compiled to C, with the state held in the packed
vector of :meth:`JointController.pack_state`; ``"casadi"`` runs the same function in CasADi's
virtual machine (slow; what ``"compiled"`` falls back to, with a warning, when no C compiler is
found); ``"numpy"`` runs ``_compute``, the readable numpy reference the tests compare the law
against. All three give the same trajectories to round-off.

Every controller runs one independent controller per joint, vectorised over the joints. A
controller's only randomness is drawn in :meth:`JointController.initialize` from
``numpy.random.default_rng(seed)``, so a run is a pure function of its seed.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from nnpid_cosim.blocks.base import Block, Port
from nnpid_cosim.constants import N_JOINTS, STEP, U_MAX
from nnpid_cosim.errors import check_choice
from nnpid_cosim.seeds import resolve_seed

if TYPE_CHECKING:  # imported in as_iosys: python-control is a slow import (matplotlib, scipy)
    import control

    from nnpid_cosim.blocks.symbolic_step import SymbolicStep

__all__ = ["JointController", "N_JOINTS", "DEFAULT_TS", "DEFAULT_U_MAX", "BACKENDS"]

#: control period (s)
DEFAULT_TS = STEP
#: drive-command limit (V), the drive's (:data:`~nnpid_cosim.constants.U_MAX`); commands are
#: saturated to [-DEFAULT_U_MAX, DEFAULT_U_MAX]
DEFAULT_U_MAX = U_MAX


_SHAPE = (N_JOINTS,)

#: accepted values of ``backend``
BACKENDS = ("compiled", "casadi", "numpy")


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
        Control period Ts (s), also the block's ``sample_period``. Default
        :data:`nnpid_cosim.constants.STEP` (1 ms).
    u_max : float
        Saturation of the drive command (V). Default 5.
    seed : int, None or "random"
        Seed of the ``numpy.random.Generator`` that draws the initial state (random initial
        weights); unused by deterministic initialisations. None (the default) is
        :data:`nnpid_cosim.constants.DEFAULT_SEED` (1000); ``"random"`` draws a seed, kept
        as :attr:`seed` (:func:`nnpid_cosim.seeds.resolve_seed`).
    backend : {"compiled", "casadi", "numpy"}
        Who computes a sample (see the module docstring). Default "compiled".

    Notes
    -----
    Subclasses implement ``_initial_state(rng) -> dict[str, ndarray]`` (float arrays only),
    the pure law ``_compute(state, r, y) -> (u, new_state)`` that must not modify ``state``
    (the numpy reference) and ``_diagnostic_arrays(state)``, and state their CasADi law
    in ``law_spec()`` (built from :mod:`~nnpid_cosim.controllers.laws`).
    """

    input_ports = {
        "r": Port(N_JOINTS, "rad", "reference joint angles"),
        "y": Port(N_JOINTS, "rad", "measured joint angles"),
    }
    output_ports = {"u": Port(N_JOINTS, "V", "drive commands, saturated to +-u_max")}
    direct_feedthrough = True

    def __init__(
        self,
        ts: float = DEFAULT_TS,
        u_max: float = DEFAULT_U_MAX,
        seed: int | str | None = None,
        backend: str = "compiled",
    ) -> None:
        if not np.isfinite(ts) or ts <= 0:
            raise ValueError(f"ts must be a positive sample period in s, got {ts!r}")
        if not np.isfinite(u_max) or u_max <= 0:
            raise ValueError(f"u_max must be a positive voltage in V, got {u_max!r}")
        seed = resolve_seed(seed)
        check_choice("backend", backend, BACKENDS, quote=True)
        self.ts = float(ts)
        self.u_max = float(u_max)
        self.seed = seed
        self.backend = backend
        self.sample_period = self.ts
        self._state: dict[str, np.ndarray] = {}
        self._last: dict[str, np.ndarray] | None = None
        self._pending = None
        self._runner = None
        self._layout_cache: list[tuple[str, tuple[int, ...]]] | None = None
        self.initialize(0.0)

    # -- to be provided by subclasses ----------------------------------------------------
    def _initial_state(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def _compute(
        self, state: Mapping[str, np.ndarray], r: np.ndarray, y: np.ndarray
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        raise NotImplementedError

    def _diagnostic_arrays(self, state: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def law_spec(self):
        """The CasADi law of this instance (a
        :class:`~nnpid_cosim.controllers.laws.base.JointLawSpec`): each controller class states
        its own, next to its settings. This default raises ``TypeError``: a controller class
        without a law has no compiled backend, accelerated form or FMU."""
        raise TypeError(f"no CasADi law for {type(self).__name__}: it states no law_spec()")

    # -- the compiled law ------------------------------------------------------------------
    def _setup_runner(self) -> None:
        """Build (or fetch) the compiled law and bind this instance's buffers."""
        from .laws import compiled_law

        law, runner = compiled_law(self, self.backend)
        if self.backend == "compiled" and runner.library_path is None:
            warnings.warn(
                f"{type(self).__name__}: no C compiler found; the control law runs in "
                "CasADi's virtual machine (slow). Install gcc, or pass backend='numpy'.",
                RuntimeWarning,
                stacklevel=3,
            )
        self.law = law
        self._runner = runner
        x_in, self._r_in, self._y_in, p_in = runner.inputs
        p_in[:] = law.parameter_values
        self._x_in = x_in
        self._x_out, self._u_out, self._d_out = runner._outputs
        views, i = {}, 0
        for k, shape in self._layout():
            size = int(np.prod(shape))
            view = x_in[i : i + size].reshape(shape)
            view.flags.writeable = False
            views[k] = view
            i += size
        self._views = MappingProxyType(views)
        self._evaluate = runner.evaluate

    _RUNNER_FIELDS = ("_runner", "_x_in", "_r_in", "_y_in", "_x_out", "_u_out", "_d_out",
                      "_views", "_evaluate", "law")  # fmt: skip

    def __getstate__(self) -> dict:
        """Pickling and ``copy.deepcopy``: the compiled runner is rebuilt, the state kept."""
        d = self.__dict__.copy()
        if d.get("_runner") is not None:
            d["_packed"] = self.pack_state()
            d["_diag"] = self._d_out.copy()
            for key in self._RUNNER_FIELDS:
                d.pop(key, None)
            d["_runner"] = None
            d["_pending"] = None
        return d

    def __setstate__(self, d: dict) -> None:
        packed, diag = d.pop("_packed", None), d.pop("_diag", None)
        self.__dict__.update(d)
        if packed is not None:
            self._setup_runner()
            self._x_in[:] = packed
            self._d_out[:] = diag

    # -- state -----------------------------------------------------------------------------
    @property
    def state(self) -> Mapping[str, np.ndarray]:
        """The committed state by name (float arrays).

        With the numpy backend a dict that a sample replaces (never modifies); with a
        compiled backend read-only views of the packed state vector, which the next
        committed sample overwrites: copy what you keep.
        """
        if self._runner is not None:
            return self._views
        return self._state

    @state.setter
    def state(self, value: Mapping[str, np.ndarray]) -> None:
        if self._runner is not None:
            self._x_in[:] = self.pack_state(value)
        else:
            self._state = {k: np.asarray(v, dtype=float) for k, v in value.items()}

    # -- block life cycle ------------------------------------------------------------------
    def initial_state(self) -> dict[str, np.ndarray]:
        """A fresh initial state (the same for the same seed)."""
        state = self._initial_state(np.random.default_rng(self.seed))
        return {k: np.array(v, dtype=float) for k, v in state.items()}

    def initialize(self, t0: float = 0.0) -> None:
        """Reset the controller to its initial state (re-drawn from ``seed``)."""
        if self.backend != "numpy" and self._runner is None:
            self._setup_runner()
        self.state = self.initial_state()
        self._pending = None
        self._last = None
        if self._runner is not None:
            self._d_out[:] = np.nan

    def _check_inputs(self, r, y) -> None:
        if np.shape(r) != (N_JOINTS,) or np.shape(y) != (N_JOINTS,):
            _vec(r, "input r")
            _vec(y, "input y")

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        """Drive commands ``u`` (V) for references ``r`` and measurements ``y`` (rad) at ``t``.

        Pure: the new state is cached and committed by :meth:`step`. A NaN in ``r`` or ``y``
        gives a NaN command (never a saturated finite one), so the master reports it.
        """
        if inputs is None:
            raise ValueError(f"{type(self).__name__} has direct feedthrough and needs inputs")
        r, y = inputs["r"], inputs["y"]
        if self._runner is not None:
            try:
                self._r_in[:] = r
                self._y_in[:] = y
            except (ValueError, TypeError):
                self._check_inputs(r, y)
                raise
            # a scalar would broadcast (the master's inputs are arrays: no np.shape call)
            if getattr(r, "shape", None) != _SHAPE or getattr(y, "shape", None) != _SHAPE:
                self._check_inputs(r, y)
            self._evaluate()
            self._pending = (t, inputs, r, y)
            return {"u": self._u_out.copy()}
        r = _vec(r, "input r")
        y = _vec(y, "input y")
        u, new = self._compute(self._state, r, y)
        self._pending = (t, r, y, u, new)
        self._last = new
        return {"u": u.copy()}

    def step(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> None:
        """Commit the state computed for the inputs at ``t`` (recomputed if not cached)."""
        pend = self._pending
        if self._runner is not None:
            r, y = inputs["r"], inputs["y"]
            # the master hands the same dict of read-only views to outputs() and step()
            fresh = pend is not None and pend[0] == t and (
                (pend[1] is inputs and pend[2] is r and pend[3] is y
                 and isinstance(r, np.ndarray) and isinstance(y, np.ndarray)
                 and not (r.flags.writeable or y.flags.writeable))
                or (np.array_equal(self._r_in, r) and np.array_equal(self._y_in, y))
            )  # fmt: skip
            if not fresh:
                self._check_inputs(r, y)
                self._r_in[:] = r
                self._y_in[:] = y
                self._evaluate()
            self._x_in[:] = self._x_out
            self._pending = None
            return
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

    def step_control(self, r: ArrayLike, y: ArrayLike) -> np.ndarray:
        """Compute the command for ``r``, ``y`` (rad, 4 each) and commit the state; return u (V)."""
        if self._runner is not None:
            self._r_in[:] = _vec(r, "r")
            self._y_in[:] = _vec(y, "y")
            self._evaluate()
            self._x_in[:] = self._x_out
            self._pending = None
            return self._u_out.copy()
        u, new = self._compute(self._state, _vec(r, "r"), _vec(y, "y"))
        self._state = new
        self._last = new
        self._pending = None
        return u

    # -- diagnostics -----------------------------------------------------------------------
    @property
    def diagnostic_names(self) -> tuple[str, ...]:
        """Names of :attr:`diagnostics` (``"kp[1]"`` .. ``"kd[4]"``, ``"R[1]"``, ...)."""
        names = self.__dict__.get("_diag_names")
        if names is None:
            arrays = self._diagnostic_arrays(self.initial_state())
            names = tuple(f"{k}[{j + 1}]" for k in arrays for j in range(N_JOINTS))
            self._diag_names = names
        return names

    @property
    def diagnostics(self) -> dict[str, float]:
        """The diagnostics of the most recent sample computed (by name, NaN before any).

        The effective gains Kp, Ki, Kd per joint (V/rad, V/(rad s), V s/rad) of the weights
        after the sample and, where they apply, R (V^2) and the guard and downdate counters.
        """
        names = self.diagnostic_names
        if self._runner is not None:
            return dict(zip(names, self._d_out.tolist(), strict=True))
        if self._last is None:
            return dict.fromkeys(names, float("nan"))
        arrays = self._diagnostic_arrays(self._last)
        values = np.concatenate([np.asarray(v, dtype=float) for v in arrays.values()])
        return dict(zip(names, values.tolist(), strict=True))

    @property
    def diagnostics_array(self) -> np.ndarray:
        """:attr:`diagnostics` as one vector in the order of :attr:`diagnostic_names` (a copy)."""
        if self._runner is not None:
            return self._d_out.copy()
        return np.array(list(self.diagnostics.values()))

    # -- python-control bridge -------------------------------------------------------------
    def _layout(self) -> list[tuple[str, tuple[int, ...]]]:
        if self._layout_cache is None:
            self._layout_cache = [(k, np.shape(v)) for k, v in self.initial_state().items()]
        return self._layout_cache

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

    def _packed_step(self, x: np.ndarray, r: np.ndarray, y: np.ndarray, runner=None):
        """One sample on a packed state, without touching the block: (x_next, u)."""
        if runner is not None:
            x_in, r_in, y_in, _ = runner.inputs
            x_in[:], r_in[:], y_in[:] = x, r, y
            x_next, u, _ = runner.evaluate()
            return x_next.copy(), u.copy()
        u, new = self._compute(self.unpack_state(x), r, y)
        return self.pack_state(new), u

    def as_iosys(self, name: str | None = None) -> control.NonlinearIOSystem:
        """This controller as a discrete-time ``control.NonlinearIOSystem`` (dt = Ts).

        Inputs ``r[1]..r[4]``, ``y[1]..y[4]`` (rad), outputs ``u[1]..u[4]`` (V): 1-based, like
        the FMU and :func:`nnpid_cosim.plants.linear.linearize`, so ``control.interconnect``
        connects the joints by name. States: the packed controller state; its initial value
        is :meth:`iosys_x0` (also stored as the attribute ``x0`` of the returned system). The
        law is the one the block uses (same backend), so both give the same trajectory.
        """
        x0 = self.pack_state(self.initial_state())
        runner = None
        if self._runner is not None:  # buffers of its own: the block may run meanwhile
            runner = self._runner.clone()
            runner.inputs[3][:] = self.law.parameter_values

        def updfcn(t, x, uin, params):
            uin = np.asarray(uin, dtype=float)
            return self._packed_step(x, uin[:N_JOINTS], uin[N_JOINTS:], runner)[0]

        def outfcn(t, x, uin, params):
            uin = np.asarray(uin, dtype=float)
            return self._packed_step(x, uin[:N_JOINTS], uin[N_JOINTS:], runner)[1]

        joints = range(1, N_JOINTS + 1)
        import control

        sys = control.NonlinearIOSystem(
            updfcn,
            outfcn,
            inputs=[f"r[{j}]" for j in joints] + [f"y[{j}]" for j in joints],
            outputs=[f"u[{j}]" for j in joints],
            states=len(x0),
            dt=self.ts,
            name=name or type(self).__name__.lower(),
        )
        sys.x0 = x0
        return sys

    def iosys_x0(self) -> np.ndarray:
        """Initial state vector of :meth:`as_iosys`."""
        return self.pack_state(self.initial_state())

    # -- the accelerated mode --------------------------------------------------------------
    symbolic_methods = ("initialize", "outputs", "step")

    def has_symbolic_step(self) -> bool:
        """Whether the controller has an accelerated form: its class keeps the life cycle
        (see :meth:`Block.has_symbolic_step`) and has a CasADi law
        (:func:`~nnpid_cosim.controllers.laws.law_spec` knows it; a controller class of
        your own has none unless it states its ``law_spec()``)."""
        if not super().has_symbolic_step():
            return False
        from .laws import law_spec

        try:
            law_spec(self)
        except TypeError:
            return False
        return True

    def symbolic_step(self, h: float, *, inline: bool = False) -> SymbolicStep:
        """The accelerated form: the compiled law in the loop (see
        :func:`~nnpid_cosim.controllers.symbolic_form.controller_symbolic_step`)."""
        from .laws import compiled_law, law_of, law_spec
        from .symbolic_form import controller_symbolic_step

        runner = None if inline else compiled_law(self)[1]
        law = law_of(self)
        return controller_symbolic_step(self, law, law_spec(self).cache_key, runner, inline)
