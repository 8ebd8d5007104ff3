"""The PID regressors shared by the PID and the PID-like networks, with anti-windup.

For each joint, with :math:`e_k = r_k - y_k` (rad) and control period :math:`T_s` (s):

.. math::

    \\rho_k = [\\,e_k,\\ z_k,\\ d_k\\,], \\qquad
    z_k = \\mathrm{clip}(z_{k-1} + T_s e_k,\\ \\pm z_{max}), \\qquad
    d_k = \\frac{e_k - e_{k-1}}{T_s}

(units rad, rad s, rad/s). Options:

* **anti-windup by conditional integration**: :math:`z_k = z_{k-1}` when the previous
  unsaturated command :math:`v_{k-1}` exceeded :math:`\\pm u_{max}` and the integral term would
  push further into that saturation, i.e. :math:`\\mathrm{sgn}(k_i e_k) = \\mathrm{sgn}(v_{k-1})`
  with :math:`k_i` the sign of the controller's integral gain;
* **derivative on the measurement** (:math:`d_k = -(y_k - y_{k-1})/T_s`, no kick from reference
  steps) and a first-order **derivative filter** with time constant :math:`T_f` (s):
  :math:`d_k = (T_f d_{k-1} + \\Delta_k)/(T_f + T_s)` with :math:`\\Delta_k` the raw difference
  (``docs/algorithms.md`` 4.5, pitfall 9);
* **bumpless start**: at the first sample :math:`e_{k-1} := e_k` (and :math:`y_{k-1} := y_k`), so
  :math:`d_0 = 0` (no derivative kick from the initial error).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["RegressorSettings", "initial_memory", "pid_regressors"]


@dataclass(frozen=True)
class RegressorSettings:
    """Settings of :func:`pid_regressors`.

    Parameters
    ----------
    ts : float
        Control period (s).
    u_max : float
        Command saturation (V), for the anti-windup test.
    z_max : float
        Clip of the integral state (rad s); ``inf`` disables the clip.
    anti_windup : bool
        Conditional integration while saturated.
    derivative : {"error", "measurement"}
        Differentiate ``e`` (the paper's D neuron) or ``-y``.
    derivative_filter : float
        Time constant T_f (s) of the first-order derivative filter; 0 = none.
    """

    ts: float = 1e-3
    u_max: float = 5.0
    z_max: float = 1.0
    anti_windup: bool = True
    derivative: str = "error"
    derivative_filter: float = 0.0

    def __post_init__(self) -> None:
        if self.derivative not in ("error", "measurement"):
            raise ValueError(
                f"derivative must be 'error' or 'measurement', got {self.derivative!r}"
            )
        if not self.z_max > 0:
            raise ValueError(f"z_max must be > 0 rad s, got {self.z_max!r}")
        if not self.derivative_filter >= 0:
            raise ValueError(f"derivative_filter must be >= 0 s, got {self.derivative_filter!r}")


def initial_memory(n_joints: int) -> dict[str, np.ndarray]:
    """Zero memories: e_prev, y_prev (rad), z (rad s), d (rad/s), v_prev (V), started (0/1)."""
    z = np.zeros(n_joints)
    return {
        "e_prev": z.copy(),
        "y_prev": z.copy(),
        "z": z.copy(),
        "d": z.copy(),
        "v_prev": z.copy(),
        "started": np.zeros(1),
    }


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
