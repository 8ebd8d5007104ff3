"""The discrete PID's sample step in numpy: the oracle of ``pid_spec``'s law.

The maths is in :mod:`nnpid_cosim.controllers.pid`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .regressors import pid_regressors

__all__ = ["step", "diagnostic_arrays"]


def step(
    ctrl, state: Mapping[str, np.ndarray], r: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The command (V) for ``r``, ``y`` (rad) and the new state of the PID ``ctrl``."""
    rho, mem = pid_regressors(r, y, state, np.sign(ctrl.gains[:, 1]), ctrl.regressor_settings)
    v = np.einsum("jk,jk->j", ctrl.gains, rho)
    mem["v_prev"] = v
    return np.clip(v, -ctrl.u_max, ctrl.u_max), mem


def diagnostic_arrays(ctrl, state: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The gains Kp, Ki, Kd per joint (V/rad, V/(rad s), V s/rad)."""
    return {"kp": ctrl.gains[:, 0], "ki": ctrl.gains[:, 1], "kd": ctrl.gains[:, 2]}
