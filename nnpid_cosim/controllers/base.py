"""The block that runs a controller's CasADi law: the plumbing shared by every controller.

:class:`JointController` is the generic law block: a controller class states its settings,
its initial state (``_initial_state(rng)``, a dictionary of float arrays) and its law
(``law_spec()``, the one CasADi sample step ``(x, r, y, p) -> (x_next, u, diag)`` of
:mod:`~nnpid_cosim.controllers.laws`), and this class turns the law into

* a co-simulation block (:class:`~nnpid_cosim.blocks.base.Block`) with input ports ``r`` and
  ``y`` (4 joint angles, rad), output port ``u`` (4 drive commands, V), direct feedthrough and
  ``sample_period = Ts``. ``outputs`` computes the pending state without committing it; ``step``
  commits it (the purity rule of the block contract);
* a plain stepper, :meth:`JointController.step_control`, for loops outside the master;
* a discrete-time ``control.NonlinearIOSystem`` (:meth:`JointController.as_iosys`) whose
  state vector is the packed controller state;
* its form in the accelerated loop (:meth:`JointController.symbolic_step`).

Backends: ``backend="compiled"`` (the default) runs the law compiled to C, with the state held
in the packed vector of :meth:`JointController.pack_state`; ``"casadi"`` runs the same function
in CasADi's virtual machine (slow; what ``"compiled"`` falls back to, with a warning, when no
C compiler is found). Both give the same trajectories to round-off. The law is the package's
only implementation of each controller's step; the tests check it against independent numpy
oracles (``tests/reference/``).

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
from nnpid_cosim.errors import accepted_text, check_choice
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
BACKENDS = ("compiled", "casadi")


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
    backend : {"compiled", "casadi"}
        Who evaluates the law (see the module docstring). Default "compiled".

    Notes
    -----
    Subclasses set their settings before calling ``super().__init__`` and implement
    ``_initial_state(rng) -> dict[str, ndarray]`` (float arrays only) and ``law_spec()``,
    their CasADi law (built from :mod:`~nnpid_cosim.controllers.laws`; its parameters declare
    the bounds that :meth:`~nnpid_cosim.controllers.laws.ControlLaw.parameter_vector`
    checks).
    """

    input_ports = {
        "r": Port(N_JOINTS, "rad", "reference joint angles"),
        "y": Port(N_JOINTS, "rad", "measured joint angles"),
    }
    output_ports = {"u": Port(N_JOINTS, "V", "drive commands, saturated to +-u_max")}
    direct_feedthrough = True

    #: whether the controller travels as a controller FMU (``build-fmu --controller``)
    exports_fmu: bool = True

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
        if backend == "numpy":
            raise ValueError(
                "backend 'numpy' was removed: the package holds one implementation of each "
                "control law, its CasADi function; backend='casadi' evaluates it without a C "
                "compiler. " + accepted_text(BACKENDS, quote=True)
            )
        check_choice("backend", backend, BACKENDS, quote=True)
        self.ts = float(ts)
        self.u_max = float(u_max)
        self.seed = seed
        self.backend = backend
        self.sample_period = self.ts
        self._pending = None
        self._runner = None
        self._layout_cache: list[tuple[str, tuple[int, ...]]] | None = None
        self.initialize(0.0)

    # -- to be provided by subclasses ----------------------------------------------------
    def _initial_state(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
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
                "CasADi's virtual machine (slow). Install gcc, or pass backend='casadi' to "
                "choose the virtual machine without this warning.",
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
        """The committed state by name (float arrays): read-only views of the packed state
        vector, which the next committed sample overwrites (copy what you keep). Assigning a
        mapping of every entry sets the state."""
        return self._views

    @state.setter
    def state(self, value: Mapping[str, np.ndarray]) -> None:
        self._x_in[:] = self.pack_state(value)

    # -- block life cycle ------------------------------------------------------------------
    def initial_state(self) -> dict[str, np.ndarray]:
        """A fresh initial state (the same for the same seed)."""
        state = self._initial_state(np.random.default_rng(self.seed))
        return {k: np.array(v, dtype=float) for k, v in state.items()}

    def initialize(self, t0: float = 0.0) -> None:
        """Reset the controller to its initial state (re-drawn from ``seed``)."""
        if self._runner is None:
            self._setup_runner()
        self.state = self.initial_state()
        self._pending = None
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

    def step(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> None:
        """Commit the state computed for the inputs at ``t`` (recomputed if not cached)."""
        pend = self._pending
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

    def step_control(self, r: ArrayLike, y: ArrayLike) -> np.ndarray:
        """Compute the command for ``r``, ``y`` (rad, 4 each) and commit the state; return u (V)."""
        self._r_in[:] = _vec(r, "r")
        self._y_in[:] = _vec(y, "y")
        self._evaluate()
        self._x_in[:] = self._x_out
        self._pending = None
        return self._u_out.copy()

    # -- diagnostics -----------------------------------------------------------------------
    @property
    def diagnostic_names(self) -> tuple[str, ...]:
        """Names of :attr:`diagnostics` (``"kp[1]"`` .. ``"kd[4]"``, ``"R[1]"``, ...)."""
        return self.law.diagnostics

    @property
    def diagnostics(self) -> dict[str, float]:
        """The diagnostics of the most recent sample computed (by name, NaN before any).

        The effective gains Kp, Ki, Kd per joint (V/rad, V/(rad s), V s/rad) of the weights
        after the sample and, where they apply, R (V^2) and the guard and downdate counters.
        """
        return dict(zip(self.diagnostic_names, self._d_out.tolist(), strict=True))

    @property
    def diagnostics_array(self) -> np.ndarray:
        """:attr:`diagnostics` as one vector in the order of :attr:`diagnostic_names` (a copy)."""
        return self._d_out.copy()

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

    def _iosys_stepper(self):
        """``(x, r, y) -> (x_next, u)``: one sample on a packed state, with buffers of its own
        (the block may run meanwhile) and without touching the block."""
        runner = self._runner.clone()
        runner.inputs[3][:] = self.law.parameter_values
        x_in, r_in, y_in, _ = runner.inputs

        def packed_step(x: np.ndarray, r: np.ndarray, y: np.ndarray):
            x_in[:], r_in[:], y_in[:] = x, r, y
            x_next, u, _ = runner.evaluate()
            return x_next.copy(), u.copy()

        return packed_step

    def as_iosys(self, name: str | None = None) -> control.NonlinearIOSystem:
        """This controller as a discrete-time ``control.NonlinearIOSystem`` (dt = Ts).

        Inputs ``r[1]..r[4]``, ``y[1]..y[4]`` (rad), outputs ``u[1]..u[4]`` (V): 1-based, like
        the FMU and :func:`nnpid_cosim.plants.linear.linearize`, so ``control.interconnect``
        connects the joints by name. States: the packed controller state; its initial value
        is :meth:`iosys_x0` (also stored as the attribute ``x0`` of the returned system). The
        law is the one the block uses (same backend), so both give the same trajectory.
        """
        x0 = self.pack_state(self.initial_state())
        packed_step = self._iosys_stepper()

        def updfcn(t, x, uin, params):
            uin = np.asarray(uin, dtype=float)
            return packed_step(x, uin[:N_JOINTS], uin[N_JOINTS:])[0]

        def outfcn(t, x, uin, params):
            uin = np.asarray(uin, dtype=float)
            return packed_step(x, uin[:N_JOINTS], uin[N_JOINTS:])[1]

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

        law, runner = (law_of(self), None) if inline else compiled_law(self)
        return controller_symbolic_step(self, law, law_spec(self).cache_key, runner, inline)
