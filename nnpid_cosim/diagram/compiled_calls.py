"""The blocks' own compiled libraries as CasADi functions for the accelerated loop.

Kept as the master's import path: the arm's calls and the ``compile`` options live with
the blocks (:mod:`nnpid_cosim.blocks.compiled_calls`, where the modular and inline builds
are described), a controller's law with the controllers
(:func:`nnpid_cosim.controllers.symbolic_form.law_call`), so that each block's own ``symbolic_step``
can use them without importing the master.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from nnpid_cosim.blocks.compiled_calls import (
    COMPILE_OPTIONS,
    CompiledCall,
    arm_substep_call,
    check_compile,
    library_call,
)

__all__ = [
    "COMPILE_OPTIONS",
    "CompiledCall",
    "arm_substep_call",
    "check_compile",
    "law_call",
    "library_call",
]


def law_call(controller: Any, function: ca.Function, inline: bool) -> CompiledCall:
    """A controller's law ``(x, r, y, p) -> (x_next, u, diag)``: the library its compiled
    backend runs, or the law's CasADi function inline
    (:func:`nnpid_cosim.controllers.symbolic_form.law_call`)."""
    if inline:
        return CompiledCall(function)
    from nnpid_cosim.controllers.laws import compiled_law
    from nnpid_cosim.controllers.symbolic_form import law_call as call

    return call(function, compiled_law(controller)[1], inline)
