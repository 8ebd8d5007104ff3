"""The accelerated form of a controller with a CasADi law: its compiled law in the loop.

What :meth:`JointController.symbolic_step <nnpid_cosim.controllers.base.JointController.
symbolic_step>` returns, kept apart so that the controller base stays small: the law's
function (:func:`~nnpid_cosim.controllers.laws.law_of`) called in the fused step, in the
library the compiled backend runs (:func:`law_call`) or inline, with the packed state as
``x``, the law's numeric settings as ``p`` and the diagnostics as the logged signals. The
controller hands in its law, so that this module imports no controller (and joins no import
circle of theirs).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from nnpid_cosim.blocks.compiled_calls import CompiledCall, library_call
from nnpid_cosim.blocks.log_signals import log_interface
from nnpid_cosim.blocks.symbolic_step import SymbolicStep
from nnpid_cosim.element_names import element_base

__all__ = ["controller_symbolic_step", "law_call"]


def law_call(function: ca.Function, runner: Any, inline: bool) -> CompiledCall:
    """A controller's law ``(x, r, y, p) -> (x_next, u, diag)`` as called in the fused
    step: the library of ``runner`` (its compiled backend, shared by every controller with
    the same structural options, :func:`~nnpid_cosim.controllers.laws.compiled_law`), or
    the law's CasADi function inline (also when ``runner`` runs another function)."""
    if inline:
        return CompiledCall(function)
    if getattr(runner, "name", None) != function.name():  # pragma: no cover - defensive
        return CompiledCall(function)
    return library_call(runner, function, inline)


def _diagnostic_groups(ctrl: Any, names: list[str]) -> dict[str, list[int]]:
    """``{signal: indices into the law's diagnostics}`` of the logged signals (``"kp"``:
    the indices of ``"kp[1]"`` .. ``"kp[4]"``); empty when the block logs none."""
    groups: dict[str, list[int]] = {}
    if log_interface(ctrl) is None:
        return groups
    for i, n in enumerate(names):
        groups.setdefault(element_base(n), []).append(i)
    return groups


def controller_symbolic_step(
    ctrl: Any, law: Any, spec_key: tuple | None, runner: Any, inline: bool
) -> SymbolicStep:
    """The :class:`~nnpid_cosim.blocks.symbolic_step.SymbolicStep` of the controller block
    ``ctrl`` over its period.

    Parameters
    ----------
    ctrl : JointController
        The block (its state layout, its packed state, its compiled buffers).
    law : ControlLaw
        Its law (:func:`~nnpid_cosim.controllers.laws.law_of`).
    spec_key : tuple or None
        The law specification's cache key (the structure), None when it has none.
    runner : compiled function or None
        The compiled law its backend runs (None with ``inline=True``).
    inline : bool
        As in :meth:`~nnpid_cosim.blocks.base.Block.symbolic_step`.
    """
    compiled = law_call(law.function, runner, inline)
    function = compiled.function
    memo: dict[int, Any] = {}

    def call(x, p, ins):
        key = id(ins)
        if key not in memo:
            memo[key] = (ins, function(x, ins["r"], ins["y"], p))
        return memo[key][1]

    groups = _diagnostic_groups(ctrl, list(law.diagnostics))

    def log(t, x, p, ins, tab):
        d = call(x, p, ins)[2]
        return {g: ca.vertcat(*[d[i] for i in idx]) for g, idx in groups.items()}

    def set_state(x):
        ctrl.state = ctrl.unpack_state(np.asarray(x, dtype=float))

    arrays, offset = {}, 0
    for name, shape in ctrl._layout():
        size = int(np.prod(shape))
        arrays[name] = (offset, offset + size)
        offset += size
    extra: dict[str, Any] = {"function": function, "state_arrays": arrays}
    if ctrl._runner is not None:  # the compiled state vector itself
        x_in = ctrl._x_in

        def fast_set_state(x):
            x_in[:] = x

        extra["fast_set_state"] = fast_set_state

    key = ("JointController", spec_key or ("function", id(function)), len(law.initial_state),
           len(law.parameter_values), function.name())  # fmt: skip
    return SymbolicStep(
        key, ctrl.pack_state(), law.parameter_values,
        outputs=lambda t, x, p, ins, tab: {"u": call(x, p, ins)[1]},
        update=lambda t, x, p, ins, tab: (call(x, p, ins)[0], None),
        log=log if groups else None, set_state=set_state, extra=extra,
        libraries=compiled.libraries,
    )  # fmt: skip
