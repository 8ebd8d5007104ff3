"""Symbolic (CasADi) forms of blocks: what the accelerated run mode fuses into one function.

A :class:`SymbolicStep` describes one block over one of its periods as CasADi expressions of
symbols the accelerated master supplies: the sample time ``t`` (s), the block's state ``x``,
its numeric parameters ``p`` and its inputs, plus an optional exogenous ``table`` (values
computed in Python before the loop, one row per sample: the draws of a noise block, the
samples of a reference that is a pure function of time). It mirrors the block contract:
``outputs(t, x, p, inputs, table)`` is the block's :meth:`~nnpid_cosim.blocks.Block.outputs`
(``inputs`` is None without direct feedthrough) and ``update(t, x, p, inputs, table)`` its
:meth:`~nnpid_cosim.blocks.Block.step` over the block's period, returning the next state and
a vector of per-step *monitor* values that :attr:`SymbolicStep.check` turns into the error
the block would have raised (the arm's Newton residual, a payload out of range).

Numbers that may change between runs (gains, constants, the plant's parameters) go into
``p``, a runtime input of the compiled loop; everything the expressions' *structure* depends
on goes into :attr:`SymbolicStep.key`. Equal keys must give equal expressions: the
accelerated master reuses a compiled loop for an equal key.

Each block carries its own form: :meth:`~nnpid_cosim.blocks.base.Block.symbolic_step`,
defined in the block's own file (the library's, and the way to make a block of your own
acceleratable). :func:`symbolic_form` asks the block for it when
:meth:`~nnpid_cosim.blocks.base.Block.has_symbolic_step` says it has one, and otherwise, for
a source (no inputs, no ``step``), tabulates its samples by calling its ``outputs`` before the
loop. :data:`ACCELERATED_BLOCKS` is derived from the library's block classes and the
registered controllers. This module knows no block: it holds only that choice and the
tabulated sources; the fusion of the forms into one loop is :mod:`.fused_loop`.
"""

from __future__ import annotations

import functools
import inspect
from typing import Any

import numpy as np

from ..blocks.base import Block
from ..blocks.symbolic_step import StepFailure, SymbolicStep
from ..errors import accepted_text

__all__ = [
    "ACCELERATED_BLOCKS",
    "StepFailure",
    "SymbolicStep",
    "accepted_forms",
    "has_symbolic_form",
    "symbolic_form",
]

# SymbolicStep (and StepFailure, Outputs) live with the block contract, in
# nnpid_cosim.blocks.symbolic_step: a block's own symbolic_step() returns one.


def _tabulated(block, h: float) -> SymbolicStep:
    """A source (no inputs, no step): its samples, computed by its own ``outputs``."""
    ports = [(name, port.width) for name, port in block.output_ports.items()]
    width = sum(w for _, w in ports)

    def table(times: np.ndarray) -> np.ndarray:
        out = np.empty((len(times), width))
        for j, t in enumerate(times.tolist()):
            values = block.outputs(t, None)
            i = 0
            for name, w in ports:
                out[j, i : i + w] = values[name]
                i += w
        return out

    def outputs(t, x, p, ins, tab):
        out, i = {}, 0
        for name, w in ports:
            out[name] = tab[i : i + w]
            i += w
        return out

    return SymbolicStep(("tabulated", tuple(ports)), np.zeros(0), np.zeros(0), outputs,
                        table_width=width, table=table)  # fmt: skip


@functools.cache
def _accelerated_blocks() -> tuple[str, ...]:
    """The names of the library's block classes (:data:`nnpid_cosim.blocks.LIBRARY`, in its
    order) and of the registered controllers' classes that have a symbolic form."""
    from nnpid_cosim import blocks
    from nnpid_cosim.controllers import CONTROLLERS

    classes = [getattr(blocks, name) for name in blocks.LIBRARY]
    classes += [cls for cls, _ in CONTROLLERS.values()]
    block_classes = [c for c in classes if isinstance(c, type) and issubclass(c, Block)]
    names = [c.__name__ for c in block_classes if c.defines_symbolic_step()]
    return tuple(dict.fromkeys(names))


def __getattr__(name: str) -> Any:
    """:data:`ACCELERATED_BLOCKS`, derived on first use (it imports the whole library)."""
    if name == "ACCELERATED_BLOCKS":
        return _accelerated_blocks()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: The classes with a symbolic form of their own (names, in the library's order), derived
#: from the blocks on first use; see :func:`accepted_forms` for everything accepted.
ACCELERATED_BLOCKS: tuple[str, ...]


def accepted_forms() -> list[str]:
    """What the accelerated mode accepts, for its refusals: :data:`ACCELERATED_BLOCKS` and
    the kinds of blocks accepted without a class of the library."""
    return [
        *_accelerated_blocks(),
        "any source without inputs and without step (QuinticReference, SineReference, "
        "PayloadChange, ...: tabulated before the loop)",
        "Subsystems of these",
        "any block with a symbolic_step(h) method",
    ]


def has_symbolic_form(block: Block) -> bool:
    """Whether :func:`symbolic_form` accepts ``block``: it has a symbolic step of its own
    (:meth:`~nnpid_cosim.blocks.base.Block.has_symbolic_step`), or it is a source without
    inputs and without ``step`` (tabulated)."""
    if block.has_symbolic_step():
        return True
    return not block.input_ports and type(block).step is Block.step


@functools.cache
def _takes_inline(method: Any) -> bool:
    """Whether a ``symbolic_step`` function accepts the ``inline`` keyword (a block of your
    own may define ``symbolic_step(self, h)``)."""
    parameters = inspect.signature(method).parameters.values()
    return any(p.name == "inline" or p.kind is p.VAR_KEYWORD for p in parameters)


def symbolic_form(block: Block, h: float, *, inline: bool = False) -> SymbolicStep:
    """The :class:`SymbolicStep` of ``block`` stepped with period ``h`` (s), from its current
    (just initialised) state.

    ``inline=False`` (default): the arm's step and the controllers' laws are called in
    their own compiled libraries (:mod:`nnpid_cosim.blocks.compiled_calls`); ``inline=True``:
    their CasADi functions are part of the form, to be compiled with the fused step.

    Raises
    ------
    TypeError
        When the block has no symbolic form (see :func:`accepted_forms`).
    """
    if block.has_symbolic_step():
        if _takes_inline(type(block).symbolic_step):
            return block.symbolic_step(h, inline=inline)
        return block.symbolic_step(h)
    if not block.input_ports and type(block).step is Block.step:
        return _tabulated(block, h)
    raise TypeError(
        f"{type(block).__name__} has no symbolic form; " + accepted_text(accepted_forms())
    )
