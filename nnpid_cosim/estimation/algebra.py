"""Square-root algebra of the cubature Kalman filter: QR triangularisation, closed-form
rank-one Cholesky updates and downdates, cubature points and the random-walk time update.

All functions work on stacks of matrices (leading batch axes) and are pure.

* :func:`tria` -- the lower square root of :math:`A A^T` by QR;
* :func:`rank1_factor`, :func:`rank1_apply` -- the closed-form factor ``L`` of
  :math:`I + \\sigma a a^T` and the product :math:`S L` (:math:`\\sigma = -1`: a downdate,
  which exists iff :math:`\\lVert a\\rVert^2 < 1`);
* :func:`chol_update`, :func:`chol_downdate` -- :math:`S S^T \\pm v v^T` in square-root form;
* :func:`cubature_points` -- :math:`X_i = x + S\\xi_i`;
* :func:`sr_time_update` -- :math:`\\mathrm{tria}([S,\\ S_Q])`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "tria",
    "rank1_factor",
    "rank1_apply",
    "chol_update",
    "chol_downdate",
    "cubature_points",
    "sr_time_update",
    "BETA_MIN",
]


def tria(a: np.ndarray) -> np.ndarray:
    """Lower-triangular square root of :math:`A A^T` by QR triangularisation.

    Parameters
    ----------
    a : numpy.ndarray, shape (..., n, k)
        Any (stack of) matrix with ``k >= n``... or ``k < n`` (then ``A A^T`` is singular and
        the result has zero trailing columns).

    Returns
    -------
    numpy.ndarray, shape (..., n, n)
        Lower-triangular ``S`` with :math:`S S^T = A A^T` and a non-negative diagonal.
    """
    a = np.asarray(a, dtype=float)
    n, k = a.shape[-2], a.shape[-1]
    if k < n:
        pad = np.zeros(a.shape[:-1] + (n - k,))
        a = np.concatenate([a, pad], axis=-1)
    r = np.linalg.qr(np.swapaxes(a, -1, -2), mode="r")[..., :n, :]
    s = np.swapaxes(r, -1, -2)
    sign = np.where(np.diagonal(s, axis1=-2, axis2=-1) < 0.0, -1.0, 1.0)
    return s * sign[..., None, :]


#: smallest admissible beta_n of a downdate (below it the downdate counts as failed)
BETA_MIN = 1e-12
_BETA_MIN = BETA_MIN


def rank1_factor(a: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Cholesky factor ``L`` of :math:`I + \\sigma a a^T` in closed form, and validity flags.

    With :math:`\\beta_0 = 1`, :math:`\\beta_j = 1 + \\sigma\\sum_{i\\le j} a_i^2`:
    :math:`L_{jj} = \\sqrt{\\beta_j/\\beta_{j-1}}` and
    :math:`L_{ij} = \\sigma a_i a_j / \\sqrt{\\beta_{j-1}\\beta_j}` for ``i > j``. The factor
    exists iff every :math:`\\beta_j > 0` (for a downdate, :math:`\\sigma = -1`:
    :math:`\\lVert a\\rVert < 1`); where it does not, ``L = I`` and the flag is False.

    Parameters
    ----------
    a : numpy.ndarray, shape (..., n)
    sigma : float
        +1 (update) or -1 (downdate).

    Returns
    -------
    low : numpy.ndarray, shape (..., n, n)
    ok : numpy.ndarray of bool, shape (...)
    """
    n = a.shape[-1]
    upper, strict, eye = _masks(n)
    a2 = a * a
    beta = 1.0 + sigma * (a2 @ upper)  # 1 + sigma * cumsum(a^2)
    ok = beta[..., -1] > _BETA_MIN
    if not ok.all():
        a = a * ok[..., None]
        a2 = a * a
        beta = 1.0 + sigma * (a2 @ upper)
    beta_prev = 1.0 + sigma * (a2 @ strict)
    scaled = a / np.sqrt(beta_prev * beta)
    low = (a[..., :, None] * scaled[..., None, :]) * (sigma * strict.T)
    low += np.sqrt(beta / beta_prev)[..., None, :] * eye
    return low, ok


def rank1_apply(s: np.ndarray, a: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """:math:`S L` with ``L`` from :func:`rank1_factor`, without forming ``L``.

    :math:`(SL)_{kj} = S_{kj}\\sqrt{\\beta_j/\\beta_{j-1}}
    + \\sigma\\,\\frac{a_j}{\\sqrt{\\beta_{j-1}\\beta_j}}\\sum_{i>j} S_{ki} a_i`, so
    :math:`(SL)(SL)^T = S(I + \\sigma a a^T)S^T`. Where the factor does not exist, ``S`` is
    returned unchanged and the flag is False.

    Parameters
    ----------
    s : numpy.ndarray, shape (..., n, n)
    a : numpy.ndarray, shape (..., n)
        Whitened update vector :math:`S^{-1}v`.
    sigma : float
        +1 (update) or -1 (downdate).

    Returns
    -------
    s_new : numpy.ndarray, shape (..., n, n)
    ok : numpy.ndarray of bool, shape (...)
    """
    upper, strict, _ = _masks(a.shape[-1])
    a2 = a * a
    beta = 1.0 + sigma * (a2 @ upper)
    ok = beta[..., -1] > _BETA_MIN
    if not ok.all():
        a = a * ok[..., None]
        a2 = a * a
        beta = 1.0 + sigma * (a2 @ upper)
    root = np.sqrt((beta - sigma * a2) * beta)  # sqrt(beta_{j-1} beta_j)
    d = beta / root
    c = (sigma * a) / root
    tail = (s * a[..., None, :]) @ strict.T  # sum_{i > j} S_ki a_i
    return s * d[..., None, :] + tail * c[..., None, :], ok


_MASKS: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _masks(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(upper-triangular ones, strictly upper ones, identity) of size n, cached read-only."""
    masks = _MASKS.get(n)
    if masks is None:
        masks = (np.triu(np.ones((n, n))), np.triu(np.ones((n, n)), 1), np.eye(n))
        for m in masks:
            m.setflags(write=False)
        _MASKS[n] = masks
    return masks


def _rank1_modify(s: np.ndarray, v: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(s, dtype=float)
    v = np.asarray(v, dtype=float)
    a = np.linalg.solve(s, v[..., None])[..., 0]
    out, ok = rank1_apply(s, a, sigma)
    ok = ok & np.all(np.isfinite(out), axis=(-2, -1))
    out = np.where(ok[..., None, None], out, s)
    return out, ok


def chol_update(s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rank-one Cholesky update: lower ``S'`` with :math:`S'S'^T = S S^T + v v^T`.

    Parameters
    ----------
    s : numpy.ndarray, shape (..., n, n)
        Lower-triangular square root with a positive diagonal.
    v : numpy.ndarray, shape (..., n)
        Update vector (units of the state).

    Returns
    -------
    numpy.ndarray, shape (..., n, n)
    """
    out, _ = _rank1_modify(s, v, 1.0)
    return out


def chol_downdate(s: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rank-one Cholesky downdate: lower ``S'`` with :math:`S'S'^T = S S^T - v v^T`.

    Computed as :math:`S' = S L` with ``L`` the closed-form Cholesky factor of
    :math:`I - a a^T`, :math:`a = S^{-1} v` (O(n^2) after the triangular solve). The downdate
    exists iff :math:`\\lVert a\\rVert < 1`.

    Parameters
    ----------
    s : numpy.ndarray, shape (..., n, n)
        Lower-triangular square root with a positive diagonal.
    v : numpy.ndarray, shape (..., n)
        Downdate vector (units of the state).

    Returns
    -------
    s_new : numpy.ndarray, shape (..., n, n)
        The downdated factor; where the downdate fails, ``s`` unchanged.
    ok : numpy.ndarray of bool, shape (...)
        False where the downdate would lose positive definiteness (and ``s`` was kept).
    """
    return _rank1_modify(s, v, -1.0)


def cubature_points(x: np.ndarray, s: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """Cubature points :math:`X_i = x + S\\xi_i`.

    Parameters
    ----------
    x : numpy.ndarray, shape (B, n)
        Means.
    s : numpy.ndarray, shape (B, n, n)
        Square roots of the covariances.
    xi : numpy.ndarray, shape (m, n)
        Unit points of a rule (:func:`~nnpid_cosim.estimation.cubature.cubature_rule`).

    Returns
    -------
    numpy.ndarray, shape (B, m, n)
    """
    return x[..., None, :] + xi @ np.swapaxes(s, -1, -2)


def _as_sqrt_q(sqrt_q, n: int) -> np.ndarray | None:
    if sqrt_q is None:
        return None
    arr = np.asarray(sqrt_q, dtype=float)
    if arr.ndim == 0:
        if arr == 0.0:
            return None
        if arr < 0.0:
            raise ValueError(f"sqrt_q must be >= 0, got {float(arr)!r}")
        return arr * np.eye(n)
    if arr.ndim == 1:
        if arr.shape != (n,) or np.any(arr < 0):
            raise ValueError(f"sqrt_q as a vector must have shape ({n},) and be >= 0")
        return np.diag(arr)
    if arr.shape[-2:] != (n, n):
        raise ValueError(f"sqrt_q must be a scalar, ({n},) or (..., {n}, {n}); got {arr.shape}")
    return arr


def sr_time_update(s: np.ndarray, sqrt_q: ArrayLike | None = None) -> np.ndarray:
    """Random-walk time update of the square root: :math:`\\mathrm{tria}([S,\\ S_Q])`.

    Parameters
    ----------
    s : numpy.ndarray, shape (B, n, n)
        Posterior square root at ``k-1``.
    sqrt_q : None, float, array (n,), (n, n) or (B, n, n)
        Square root of the process-noise covariance ``Q`` (units of the state per step): a
        scalar means :math:`S_Q = \\sqrt{q} I` with the scalar being :math:`\\sqrt{q}`, a vector
        a diagonal :math:`S_Q`. None or 0 means ``Q = 0`` (``S`` is returned unchanged).

    Returns
    -------
    numpy.ndarray, shape (B, n, n)
    """
    sq = _as_sqrt_q(sqrt_q, s.shape[-1])
    if sq is None:
        return s
    sq = np.broadcast_to(sq, s.shape)
    return tria(np.concatenate([s, sq], axis=-1))
