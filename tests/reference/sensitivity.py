"""The plant-sensitivity estimate in numpy: the oracle of the laws' estimator.

The maths is in :mod:`nnpid_cosim.controllers.sensitivity`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from nnpid_cosim.controllers.sensitivity import SensitivitySettings

__all__ = ["update_sensitivity"]


def update_sensitivity(
    y: np.ndarray, mem: Mapping[str, np.ndarray], settings: SensitivitySettings, u_max: float
) -> np.ndarray:
    """The new estimate :math:`\\hat g_k` (rad/V) from ``y_k`` and the memories (pure).

    The caller stores ``y``/``u`` histories (``y1 <- y``, ``y2 <- y1``, ``u1 <- u``,
    ``u2 <- u1``) and ``n_samples`` after computing the command.
    """
    g = mem["g"]
    if settings.mode == "fixed" or mem["n_samples"][0] < 2:
        return g
    u1, u2 = mem["u1"], mem["u2"]
    du = u1 - u2
    d2y = y - 2.0 * mem["y1"] + mem["y2"]
    g_new = g + (settings.mu * du) * (d2y - g * du) / (settings.lam + du * du)
    # hold while saturated (one test in the common unsaturated case)
    if max(np.abs(u1).max(), np.abs(u2).max()) >= u_max:
        held = (np.abs(u1) >= u_max) | (np.abs(u2) >= u_max)
        g_new = np.where(held, g, g_new)
    # reset on a sign flip away from the polarity or a magnitude below g_min
    polarity = 1.0 if settings.g0 > 0 else -1.0
    signed = g_new * polarity
    if signed.min() < settings.g_min or (settings.g_min == 0.0 and signed.min() <= 0.0):
        bad = (signed < settings.g_min) | (signed <= 0.0)
        g_new = np.where(bad, settings.g0, g_new)
    return g_new
