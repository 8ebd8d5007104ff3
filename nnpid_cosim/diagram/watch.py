"""Watching the learners: the weight check every learning controller gets, in every diagram.

A learning controller (a block whose class sets ``learning_block = True``: NNPID, CKF-NNPID,
NNPID-AC, ...) can diverge: a too large learning rate or initial covariance drives its
weights to 1e150 while the run goes on. Every diagram therefore watches every learning
block with :func:`weight_check` after each of its steps, wherever it runs (Python diagrams,
diagram files, subsystems, both run modes, sweeps): a weight that is not finite or exceeds
:data:`WEIGHT_LIMIT` in magnitude stops the run with
:class:`~nnpid_cosim.diagram.DivergenceError`, naming the block, the weight and the time,
with the partial result in ``.result``. ``Diagram.add(name, block, watch=False)`` (in a
diagram file ``watch = false`` in the block's table) turns it off for that block.

The check declares a vectorised form (:meth:`WeightCheck.vectorised`, the
:class:`VectorisedCheck` protocol): the name of a state array and a bound, meaning "passes
at every tick where max |x[name]| <= bound". The accelerated run mode evaluates a check that
declares one on all ticks at once and calls it only where the bound is exceeded; any other
check is called tick by tick. A check of your own declares one the same way, by a method
``vectorised()``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..blocks.base import Block
from ..constants import WEIGHT_LIMIT
from .errors import WatchCheck

__all__ = ["UNWATCHED", "WEIGHT_LIMIT", "VectorisedCheck", "WeightCheck", "is_learner",
           "vectorised_form", "weight_check", "with_default_watches"]  # fmt: skip


@runtime_checkable
class VectorisedCheck(Protocol):
    """A watch check with a declared vectorised form: ``vectorised()`` returns ``(state
    array, bound)``, meaning the check passes at every tick where ``max |x[array]| <=
    bound`` (NaN exceeds it), or None when it has none. Checked with
    ``isinstance(check, VectorisedCheck)``."""

    def __call__(self, block: Block) -> str | None: ...

    def vectorised(self) -> tuple[str, float] | None: ...


def vectorised_form(check: Any) -> tuple[str, float] | None:
    """The declared vectorised form ``(state array, bound)`` of a watch check
    (:class:`VectorisedCheck`), None for a check that declares none: those are called tick
    by tick."""
    form = check.vectorised() if isinstance(check, VectorisedCheck) else None
    return None if form is None else (str(form[0]), float(form[1]))


class WeightCheck:
    """A :meth:`Diagram.watch` check of a learning controller's weights ``state["w"]``.

    Made by :func:`weight_check`. Calling it with a block returns None while every weight
    is finite with magnitude <= :attr:`limit`, otherwise a message naming the worst weight
    (joint and index) and its value.

    Parameters
    ----------
    limit : float
        Largest accepted weight magnitude (dimensionless: the weights are gains of the
        normalised network, not angles).
    """

    __slots__ = ("_limit", "_squared")

    def __init__(self, limit: float = WEIGHT_LIMIT) -> None:
        if isinstance(limit, bool) or not isinstance(limit, (int, float, np.floating)):
            raise TypeError(f"weight_check: limit must be a number, got {limit!r}")
        self._limit = float(limit)
        # sum(w^2) <= limit^2 bounds every |w| by the limit (one BLAS call, False for NaN
        # and Inf); only when it fails is the largest |w| looked at
        self._squared = self._limit**2 if 0.0 <= self._limit <= 1e150 else -1.0

    @property
    def limit(self) -> float:
        """The largest accepted weight magnitude (dimensionless; read-only)."""
        return self._limit

    def vectorised(self) -> tuple[str, float] | None:
        """The declared vectorised form ``(state array, bound)``: the check passes at every
        tick where ``max |x[array]| <= bound`` (NaN exceeds it). None for a subclass that
        redefines the call without redefining this (it is then called tick by tick)."""
        if type(self).__call__ is not WeightCheck.__call__:
            return None
        return "w", self._limit

    def __call__(self, block: Block) -> str | None:
        w = block.state["w"]  # type: ignore[attr-defined]  # a learner's weights
        if np.vdot(w, w) <= self._squared:
            return None
        limit = self._limit
        worst = float(np.max(np.abs(w)))
        if worst <= limit:  # False for NaN too
            return None
        magnitude = np.where(np.isnan(w), np.inf, np.abs(w))
        joint, index = np.unravel_index(int(np.argmax(magnitude)), np.shape(w))
        value = float(np.asarray(w)[joint, index])
        return (
            f"its weights diverged: weight {index + 1} of {np.shape(w)[1]} of joint {joint + 1} "
            f"= {value:.6g} (limit |w| <= {limit:g})"
        )

    def __repr__(self) -> str:
        return f"weight_check(limit={self._limit:g})"


def weight_check(limit: float = WEIGHT_LIMIT) -> WeightCheck:
    """A :meth:`Diagram.watch` check of a learning controller's weights ``state["w"]``.

    Returns a :class:`WeightCheck`: None while every weight is finite with magnitude <=
    ``limit`` (dimensionless), otherwise a message naming the worst weight (joint and
    index) and its value. The limit is the check's public, read-only ``limit`` attribute.
    """
    return WeightCheck(limit)


class _Unwatched:
    """The marker of ``Diagram.add(..., watch=False)`` among a block's watches."""

    __slots__ = ()

    def __call__(self, block: Block) -> None:  # pragma: no cover - removed before a run
        return None

    def __repr__(self) -> str:
        return "UNWATCHED"


#: Put among a block's watches by ``Diagram.add(name, block, watch=False)``: no default watch.
UNWATCHED = _Unwatched()


def is_learner(block: Any) -> bool:
    """Whether ``block`` is a learning controller (its class sets
    :attr:`~nnpid_cosim.blocks.base.Block.learning_block`)."""
    return bool(block.learning_block)


def with_default_watches(
    blocks: Mapping[str, Block], watches: Mapping[str, Sequence[WatchCheck]]
) -> dict[str, list[WatchCheck]]:
    """The watches of a (flat) diagram with :func:`weight_check` added to every learning
    block that has none and was not added with ``watch=False`` (whose marker is removed)."""
    out: dict[str, list[WatchCheck]] = {}
    for name, checks in watches.items():
        kept = [c for c in checks if c is not UNWATCHED]
        if kept or name not in blocks:
            out[name] = kept
    for name, block in blocks.items():
        given = watches.get(name, ())
        if not is_learner(block) or any(c is UNWATCHED for c in given):
            continue
        if not any(isinstance(c, WeightCheck) for c in given):
            out.setdefault(name, []).append(weight_check())
    return out
