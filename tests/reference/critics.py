"""The learned critics' pieces in numpy: the TD(0) action-state value and the HDP state value.

The maths is in :mod:`nnpid_cosim.controllers.td_critic` and
:mod:`nnpid_cosim.controllers.hdp_critic`.
"""

from __future__ import annotations

import numpy as np

from nnpid_cosim.controllers.td_critic import CURVATURE_MIN

__all__ = ["quadratic_features", "td_update", "greedy_command", "value_features"]


def quadratic_features(e: np.ndarray, d: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The features :math:`\\phi(\\bar e, \\bar d, \\bar u)` (module docstring), last axis 10.

    Parameters
    ----------
    e, d, u : numpy.ndarray
        Normalised error :math:`e/c_P`, derivative :math:`d/c_D` and command
        :math:`u/u_{max}` (dimensionless), broadcast against each other.
    """
    e, d, u = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (e, d, u)))
    return np.stack([e * e, d * d, u * u, e * d, e * u, d * u, e, d, u, np.ones_like(e)], axis=-1)


def td_update(
    theta: np.ndarray, phi_prev: np.ndarray, target: np.ndarray, rate: float
) -> tuple[np.ndarray, np.ndarray]:
    """One normalised TD(0) step per joint: the new parameters and the TD error.

    Parameters
    ----------
    theta : numpy.ndarray, shape (J, 10)
        Critic parameters (dimensionless).
    phi_prev : numpy.ndarray, shape (J, 10)
        Features of the previous sample's (e, d, u).
    target : numpy.ndarray, shape (J,)
        :math:`V_k = c_k + \\gamma E[Q(\\cdot)]` (dimensionless).
    rate : float
        Step :math:`\\alpha` in (0, 2).
    """
    delta = target - np.einsum("jf,jf->j", theta, phi_prev)
    norm = 1.0 + np.einsum("jf,jf->j", phi_prev, phi_prev)
    return theta + (rate * delta / norm)[:, None] * phi_prev, delta


def greedy_command(
    theta: np.ndarray, e: np.ndarray, d: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The normalised command minimising :math:`Q_\\theta(\\bar e, \\bar d, \\cdot)` on [-1, 1].

    Returns ``(u_star, valid)``: ``u_star`` is 0 where ``valid`` is False (curvature
    :math:`a \\le` :data:`CURVATURE_MIN`: Q has no minimum in u).
    """
    a = theta[:, 2]
    b = theta[:, 4] * e + theta[:, 5] * d + theta[:, 8]
    valid = a > CURVATURE_MIN
    u_star = np.where(valid, np.clip(-b / (2.0 * np.where(valid, a, 1.0)), -1.0, 1.0), 0.0)
    return u_star, valid


def value_features(e: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The features :math:`\\psi(\\bar e, \\bar d)` (module docstring), last axis 6.

    Parameters
    ----------
    e, d : numpy.ndarray
        Normalised error :math:`e/c_P` and derivative :math:`d/c_D` (dimensionless).
    """
    e, d = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (e, d)))
    return np.stack([e * e, d * d, e * d, e, d, np.ones_like(e)], axis=-1)
