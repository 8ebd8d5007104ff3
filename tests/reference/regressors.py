"""The PID regressors with anti-windup, in numpy: the oracle of the laws' regressors.

The maths is in :mod:`nnpid_cosim.controllers.regressors`; the settings are its
:class:`~nnpid_cosim.controllers.regressors.RegressorSettings`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from nnpid_cosim.controllers.regressors import RegressorSettings

__all__ = ["pid_regressors"]


def pid_regressors(
    r: np.ndarray,
    y: np.ndarray,
    mem: Mapping[str, np.ndarray],
    ki_sign: np.ndarray,
    settings: RegressorSettings,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Regressors :math:`\\rho_k = [e_k, z_k, d_k]` and the updated memories (pure).

    Parameters
    ----------
    r, y : numpy.ndarray, shape (J,)
        References and measurements (rad).
    mem : mapping
        Memories from :func:`initial_memory` or a previous call (``v_prev`` must hold the
        previous unsaturated command, set by the caller).
    ki_sign : numpy.ndarray, shape (J,)
        Sign of each joint's integral gain (for the anti-windup test).
    settings : RegressorSettings

    Returns
    -------
    rho : numpy.ndarray, shape (J, 3)
        [e (rad), z (rad s), d (rad/s)] per joint.
    new_mem : dict
        Updated memories (``v_prev`` passed through; the caller overwrites it). Arrays of
        ``mem`` are never modified in place.
    """
    e = r - y
    started = mem["started"][0] > 0.0
    ts = settings.ts
    z_prev = mem["z"]
    z_new = np.minimum(np.maximum(z_prev + ts * e, -settings.z_max), settings.z_max)
    if settings.anti_windup:
        v_prev = mem["v_prev"]
        # sgn(ki e) == sgn(v_prev) with both nonzero  <=>  ki e v_prev > 0
        hold = (np.abs(v_prev) > settings.u_max) & (ki_sign * e * v_prev > 0.0)
        if hold.any():
            z_new = np.where(hold, z_prev, z_new)
    rho = np.empty((e.shape[0], 3))
    rho[:, 0] = e
    rho[:, 1] = z_new
    if started:
        raw = (e - mem["e_prev"]) if settings.derivative == "error" else (mem["y_prev"] - y)
        tf = settings.derivative_filter
        d_new = raw * (1.0 / ts) if tf == 0.0 else (tf * mem["d"] + raw) * (1.0 / (tf + ts))
        rho[:, 2] = d_new
    else:  # bumpless start: e_{-1} := e_0, y_{-1} := y_0
        rho[:, 2] = 0.0
        d_new = rho[:, 2].copy()
    new_mem = {
        "e_prev": e,
        "y_prev": np.array(y, dtype=float),
        "z": z_new,
        "d": d_new,
        "v_prev": mem["v_prev"],
        "started": _ONE,
    }
    return rho, new_mem


_ONE = np.ones(1)
_ONE.setflags(write=False)
