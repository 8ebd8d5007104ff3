"""Every controller's sample step as one CasADi function, and its compiled form.

:func:`controller_law` gives the :class:`ControlLaw` of a registered controller (the
function, its state layout, its numeric settings and its diagnostics);
:func:`law_of` the same for any controller instance; :func:`compiled_law` the function
compiled to C (cached per process by its structural options and on disk by its source hash)
with fresh buffers for the caller. The controller blocks use :func:`compiled_law` by default
(``backend="compiled"``). These laws are the package's one implementation of each
controller's step; the tests compare them with numpy oracles (``tests/reference/``).
"""

from __future__ import annotations

import threading

import casadi as ca

from nnpid_cosim.plants.compiled import (
    CompiledFunction,
    VirtualMachineFunction,
    compile_function,
)

from .arm_base import ArmLawSpec, build_arm_function
from .base import (
    ControlLaw,
    JointLawSpec,
    LawParameter,
    LawState,
    build_function,
    diagnostic_names,
    parameter_entries,
)
from .common import STATE_INFO

__all__ = [
    "ControlLaw",
    "LawParameter",
    "LawState",
    "controller_law",
    "law_of",
    "law_spec",
    "compiled_law",
]


def law_spec(ctrl) -> JointLawSpec | ArmLawSpec:
    """The law specification of a controller instance: its own ``law_spec()`` (per joint,
    or MIMO for an :class:`~nnpid_cosim.controllers.arm_controller.ArmController`).

    Raises ``TypeError`` for a controller that states no law (a class of your own without
    ``law_spec()``; :class:`~nnpid_cosim.controllers.base.JointController`'s default)."""
    own = getattr(ctrl, "law_spec", None)
    if not callable(own):
        raise TypeError(f"no CasADi law for {type(ctrl).__name__}: it has no law_spec()")
    return own()


_FUNCTIONS: dict[tuple, ca.Function] = {}
_COMPILED: dict[tuple, CompiledFunction | VirtualMachineFunction] = {}
_LOCK = threading.Lock()


def _function(spec: JointLawSpec | ArmLawSpec) -> ca.Function:
    key = spec.cache_key
    with _LOCK:
        fn = _FUNCTIONS.get(key) if key else None
    if fn is None:
        fn = build_arm_function(spec) if isinstance(spec, ArmLawSpec) else build_function(spec)
        if key:
            with _LOCK:
                _FUNCTIONS[key] = fn
    return fn


def law_of(ctrl, name: str | None = None) -> ControlLaw:
    """The :class:`ControlLaw` of a controller instance (its settings and initial state)."""
    spec = law_spec(ctrl)
    layout = ctrl._layout()
    states = tuple(LawState(k, tuple(int(n) for n in s), *STATE_INFO[k]) for k, s in layout)
    return ControlLaw(
        name=name or type(ctrl).__name__,
        function=_function(spec),
        initial_state=ctrl.pack_state(ctrl.initial_state()),
        parameters=parameter_entries(spec),
        states=states,
        diagnostics=diagnostic_names(spec),
        sample_period=ctrl.ts,
    )


def controller_law(name: str, seed: int | None = None, **overrides) -> ControlLaw:
    """The :class:`ControlLaw` of a registered controller.

    Parameters
    ----------
    name : str
        A name of :data:`~nnpid_cosim.controllers.CONTROLLERS`.
    seed : int or None
        Seed of the initial weights: ``initial_state`` holds the same weights as
        ``make_controller(name, seed=seed)``.
    **overrides
        Settings replacing the stored ones, as for
        :func:`~nnpid_cosim.controllers.make_controller`.
    """
    from .. import has_control_law, make_controller

    if not has_control_law(name):
        raise ValueError(
            f"controller {name!r} has no CasADi step; controllers with a law: "
            + ", ".join(n for n in _registered() if has_control_law(n))
        )
    return law_of(make_controller(name, seed=seed, backend="casadi", **overrides), name)


def _registered() -> list[str]:
    from .. import CONTROLLERS

    return list(CONTROLLERS)


def compiled_law(
    ctrl, backend: str = "compiled"
) -> tuple[ControlLaw, CompiledFunction | VirtualMachineFunction]:
    """The law of ``ctrl`` and a runner of its function with buffers of its own.

    ``backend="compiled"`` compiles the function with gcc (``-O2``; falls back to CasADi's
    virtual machine when no compiler is found), ``"casadi"`` uses the virtual machine.
    Compiled libraries are shared by all instances with the same structural options.
    """
    law = law_of(ctrl)
    key = (law_spec(ctrl).cache_key, backend)
    with _LOCK:
        runner = _COMPILED.get(key)
    if runner is None:
        if backend == "casadi":
            runner = VirtualMachineFunction(law.function)
        else:
            runner = compile_function(law.function, expand=False, optimization="-O2")
        with _LOCK:
            _COMPILED[key] = runner
    return law, runner.clone()
