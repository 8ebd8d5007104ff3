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

from dataclasses import dataclass

import numpy as np

__all__ = ["RegressorSettings", "initial_memory"]


@dataclass(frozen=True)
class RegressorSettings:
    """Settings of the PID regressors (module docstring).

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


def __getattr__(name: str):
    """A removed numpy step names where it went (:mod:`~nnpid_cosim.controllers.removed`)."""
    from .removed import removed

    raise removed(__name__, name)
