"""Model-free estimate of the plant sensitivity used by the learning controllers.

``docs/algorithms.md`` 4.1: a local estimate :math:`\\hat g_k \\approx \\partial^2 y/\\partial u`
(rad/V: the change of the per-sample output increment per unit change of the command),
updated by the projection algorithm of model-free adaptive control,

.. math::

    \\hat g_k = \\hat g_{k-1} + \\mu\\,\\frac{\\Delta u_{k-1}\\,(\\Delta^2 y_k
        - \\hat g_{k-1}\\Delta u_{k-1})}{\\lambda + \\Delta u_{k-1}^2},

with :math:`\\Delta^2 y_k = y_k - 2y_{k-1} + y_{k-2}` and
:math:`\\Delta u_{k-1} = u_{k-1} - u_{k-2}`. It is held while the command was saturated
(pitfall 10) and reset to :math:`\\hat g_0` when its sign flips away from the actuator
polarity or its magnitude falls below ``g_min``. Only its sign is essential; the DC drive's
polarity (+V gives +angle) fixes :math:`\\hat g_0 > 0`. With ``mode="fixed"`` the estimate stays
at :math:`\\hat g_0`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SensitivitySettings", "initial_sensitivity_memory"]


@dataclass(frozen=True)
class SensitivitySettings:
    """Settings of the sensitivity estimate (module docstring).

    Parameters
    ----------
    g0 : float
        Initial / reset value (rad/V), sign = actuator polarity. Default 1.7e-4 (about the
        per-sample velocity response of the benchmark's drive at 1 ms; any positive value
        works since the estimator adapts the magnitude).
    mu : float
        Projection step (dimensionless, in (0, 2)).
    lam : float
        Regularisation (V^2), > 0.
    g_min : float
        Reset threshold (rad/V), >= 0.
    mode : {"projection", "fixed"}
        Adapt the magnitude or keep g0.
    """

    g0: float = 1.7e-4
    mu: float = 0.05
    lam: float = 1.0
    g_min: float = 1e-6
    mode: str = "projection"

    def __post_init__(self) -> None:
        if self.mode not in ("projection", "fixed"):
            raise ValueError(f"mode must be 'projection' or 'fixed', got {self.mode!r}")
        if self.g0 == 0 or not np.isfinite(self.g0):
            raise ValueError(f"g0 must be finite and nonzero (rad/V), got {self.g0!r}")
        if not 0 < self.mu < 2 or not self.lam > 0 or not self.g_min >= 0:
            raise ValueError("need 0 < mu < 2, lam > 0 V^2 and g_min >= 0 rad/V")


def initial_sensitivity_memory(n_joints: int, settings: SensitivitySettings) -> dict:
    """g (rad/V), y1, y2 (y_{k-1}, y_{k-2}, rad), u1, u2 (u_{k-1}, u_{k-2}, V), count."""
    z = np.zeros(n_joints)
    return {
        "g": np.full(n_joints, float(settings.g0)),
        "y1": z.copy(),
        "y2": z.copy(),
        "u1": z.copy(),
        "u2": z.copy(),
        "n_samples": np.zeros(1),
    }


def __getattr__(name: str):
    """A removed numpy step names where it went (:mod:`~nnpid_cosim.controllers.removed`)."""
    from .removed import removed

    raise removed(__name__, name)
