"""The blocks' own compiled libraries as CasADi functions for the accelerated loop.

The arm's Radau substep and each controller's law are compiled on their own for the normal
mode (:class:`~nnpid_cosim.plants.compiled.CompiledFunction`, cached on disk by the hash of
their source). The accelerated mode's fused step calls those libraries instead of inlining
their code (``compile="modular"``, the default): CasADi's ``casadi.external(name, library)``
stands for the compiled function in the fused graph, the generated C declares it
``extern`` and calls it, and the fused library is linked against the block's library (see
:func:`nnpid_cosim.plants.compiled.compile_source`). So only the small fused step and the
loop are compiled per diagram structure, and the arithmetic is the normal mode's own: the
same machine code runs in both modes. A controller's law is called the same way
(:func:`nnpid_cosim.controllers.symbolic_form.law_call`, through :func:`library_call`).

``compile="inline"`` keeps the former build: the blocks' CasADi functions are generated
into the fused source and compiled with it (gcc then spends seconds on the arm's
30k-instruction step; the per-step cost is measured in ``benchmarks/bench_master.py``).
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import casadi as ca

__all__ = [
    "COMPILE_OPTIONS",
    "CompiledCall",
    "arm_substep_call",
    "check_compile",
    "library_call",
]

#: the accepted values of ``compile`` of the accelerated mode
COMPILE_OPTIONS = ("modular", "inline")

_EXTERNALS: dict[str, ca.Function] = {}
_LOCK = threading.Lock()


class CompiledCall:
    """A CasADi function to call in the fused graph, and the libraries it needs linked.

    Attributes
    ----------
    function : casadi.Function
        The block's function itself (inline) or a ``casadi.external`` of its library.
    libraries : tuple of pathlib.Path
        The shared libraries the fused library must be linked against (empty inline).
    """

    def __init__(self, function: ca.Function, libraries: tuple[Path, ...] = ()) -> None:
        self.function = function
        self.libraries = libraries


def check_compile(compile: str) -> None:
    """Raise ValueError unless ``compile`` is one of :data:`COMPILE_OPTIONS`."""
    if compile not in COMPILE_OPTIONS:
        raise ValueError(
            f"compile must be one of {', '.join(map(repr, COMPILE_OPTIONS))}, got {compile!r}"
        )


def _external(name: str, library: Path) -> ca.Function:
    """``casadi.external(name, library)``, loaded once per library and process."""
    key = str(library)
    with _LOCK:
        function = _EXTERNALS.get(key)
    if function is None:
        function = ca.external(name, key)
        with _LOCK:
            _EXTERNALS[key] = function
    return function


def library_call(runner: Any, function: ca.Function, inline: bool) -> CompiledCall:
    """``function`` as called in the fused graph: a ``casadi.external`` of the library
    ``runner`` was compiled into (``runner.library_path``), or ``function`` itself inline or
    when there is no library."""
    path = getattr(runner, "library_path", None)
    if inline or path is None:  # no library (no compiler): the loop's own gcc will say so
        return CompiledCall(function)
    return CompiledCall(_external(function.name(), Path(path)), (Path(path),))


def arm_substep_call(scheme: str, newton_iterations: int, inline: bool) -> CompiledCall:
    """The arm's substep ``(x, u, tau_d, p, h) -> (x_next, residual)``: its cached library
    (the one :class:`~nnpid_cosim.plants.ArmPlant` runs), or its CasADi function inline."""
    from nnpid_cosim.plants.compiled import CompilerNotFoundError, cache_dir
    from nnpid_cosim.plants.plant import _compiled_substep
    from nnpid_cosim.plants.stepping import substep_function

    function = substep_function(scheme, newton_iterations)
    if inline:
        return CompiledCall(function)
    try:
        runner = _compiled_substep(scheme, newton_iterations, str(cache_dir()))
    except CompilerNotFoundError:
        runner = None
    return library_call(runner, function, inline)
