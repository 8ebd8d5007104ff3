"""Which internal signals a block can log, and how to read them.

A block declares logged signals itself (``log_ports`` and ``log(t)``, see
:mod:`nnpid_cosim.blocks.base`), or it offers ``diagnostics`` (a dict of scalars named
``"kp[1]"`` .. ``"kd[4]"``, ``"R[1]"``, ``"guard_events[1]"`` ...) with ``diagnostic_names``
(both declared on :class:`~nnpid_cosim.blocks.base.Block`, None there), as the learning
controllers of :mod:`nnpid_cosim.controllers` do: those are grouped into one logged signal
per name (``"ctl.kp"``, width 4) in the units of :data:`DIAGNOSTIC_UNITS`. The master
(:mod:`nnpid_cosim.diagram`) and a block's own accelerated form read them here.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, cast

import numpy as np

from ..element_names import group_elements
from .base import Block, Port

__all__ = ["DIAGNOSTIC_UNITS", "log_interface"]

#: units of the controllers' diagnostics (the effective gains of the weights, R, counters)
DIAGNOSTIC_UNITS = {
    "kp": "V/rad",
    "ki": "V/(rad s)",
    "kd": "V s/rad",
    "R": "V^2",
    "nu": "V",
    "nu_critic": "V",
}

_DESCRIPTIONS = {
    "kp": "effective proportional gain per joint",
    "ki": "effective integral gain per joint",
    "kd": "effective derivative gain per joint",
    "R": "measurement-noise variance of the weight filter per joint",
    "guard_events": "number of guard firings per joint",
    "downdate_failures": "number of failed downdates per joint",
    "nu": "innovation of the weight filter per joint",
    "nu_critic": "the critic's part of the innovation per joint (nu minus its H = 0 value)",
}


def log_interface(
    block: Block,
) -> tuple[dict[str, Port], Callable[[float], Mapping[str, Any]]] | None:
    """``(ports, log)`` of the block's logged signals, or None when it has none."""
    ports = block.log_ports
    if isinstance(ports, Mapping) and ports:
        return dict(ports), block.log
    if type(block).diagnostics is Block.diagnostics:  # declares no diagnostics
        return None
    try:
        names = block.diagnostic_names
        if names is None:
            return None
        listed = tuple(names)
    except Exception:  # noqa: BLE001 - a block whose diagnostics cannot be listed logs nothing
        return None
    groups = group_elements(listed)
    ports = {
        g: Port(len(members), DIAGNOSTIC_UNITS.get(g, "1"), _DESCRIPTIONS.get(g, g))
        for g, members in groups.items()
    }

    def log(t: float) -> dict[str, np.ndarray]:
        values = cast(Mapping[str, float], block.diagnostics)  # overridden: not None
        return {g: np.array([values[n] for n in members]) for g, members in groups.items()}

    return ports, log
