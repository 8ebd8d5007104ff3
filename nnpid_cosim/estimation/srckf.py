"""Square-root cubature Kalman filter for a random-walk parameter (weight) vector.

The filter estimates :math:`w \\in R^n` with the model

.. math::

    w_k = w_{k-1} + \\eta_k,\\ \\eta_k \\sim N(0, Q), \\qquad
    z_k = h(w_k) + v_k,\\ v_k \\sim N(0, R),

for a **batch** of independent filters at once (leading axis ``B``, e.g. the 4 joints of the
arm), vectorised over the filters and over the cubature points with numpy. The state is the
mean ``x`` (B, n) and a lower-triangular square root ``S`` (B, n, n) of the covariance,
:math:`P = S S^T`.

Time update (``algorithms.md`` 2.1)
    For :math:`f(w) = w` the cubature step is exact: :math:`\\hat w_{k|k-1} = \\hat w_{k-1}` and
    :math:`S_{k|k-1} = \\mathrm{tria}([S_{k-1},\\ S_Q])` (QR triangularisation), or
    :math:`S_{k|k-1} = S_{k-1}` when ``Q`` is None or 0 (the paper).
Measurement update (2.2, 2.3)
    Points :math:`X_i = \\hat x + S\\xi_i`, :math:`Z_i = h(X_i)`, :math:`\\hat z = \\sum W_i Z_i`,
    :math:`P_{zz} = \\sum W_i (Z_i - \\hat z)(Z_i - \\hat z)^T + R`,
    :math:`P_{xz} = \\sum W_i (X_i - \\hat x)(Z_i - \\hat z)^T`, :math:`K = P_{xz} P_{zz}^{-1}`,
    :math:`\\hat x^+ = \\hat x + K\\nu` with the innovation :math:`\\nu = z - \\hat z` (or any
    signed surrogate supplied by the caller), and :math:`P^+ = P - K P_{zz} K^T`, computed in
    square-root form by one of two exact methods:

    * ``"tria"`` (Arasaratnam & Haykin, Joseph-like):
      :math:`S^+ = \\mathrm{tria}([\\sqrt{W_i}\\,d_i\\ (W_i > 0),\\ K S_R])` with
      :math:`d_i = (X_i - \\hat x) - K(Z_i - \\hat z)`, followed by one Cholesky downdate with
      :math:`\\sqrt{|W_i|}\\,d_i` for every negative weight (the split form of 2.3);
    * ``"rank1"`` (scalar measurements only): :math:`S^+ = \\mathrm{chol}_-(S, K\\sqrt{P_{zz}})`,
      a single rank-one downdate.

    Both are exact; numerically the split form subtracts the negative-weight terms from a
    large positive sum, and when the measurement has strong odd terms (e.g. a cubic) and a
    tiny ``R`` that cancellation can make a downdate fail (counted, prior kept), whereas the
    single rank-one downdate is protected by the guard (:math:`\\lVert S^{-1}v\\rVert^2 \\le
    1 - \\varepsilon`). The controllers therefore use ``"rank1"``.

Guard for signed weights (2.4)
    The posterior is positive definite iff :math:`C = P_{zz} - P_{xz}^T P^{-1} P_{xz} \\succ 0`.
    With negative cubature weights this can fail. For a scalar measurement the guard fires
    when :math:`C \\le \\varepsilon P_{zz}` and then sets
    :math:`P_{zz} \\leftarrow P_{xz}^T P^{-1} P_{xz} / (1 - \\varepsilon)` (a local inflation of
    ``R``). For ``p > 1`` measurements it fires unless :math:`P_{zz} \\succ 0` and every
    eigenvalue :math:`\\mu` of :math:`L^{-1} B L^{-T}` (:math:`P_{zz} = L L^T`,
    :math:`B = P_{xz}^T P^{-1} P_{xz}`) is below :math:`1 - \\varepsilon`; it then scales the
    offending eigen-directions to :math:`\\mu/(1-\\varepsilon)`. If :math:`P_{zz}` itself is not
    positive definite, a scalar :math:`P_{zz}` becomes :math:`B/(1-\\varepsilon) + R` (the added
    ``R`` keeps it positive when :math:`P_{xz} = 0`), while for ``p > 1`` the update is skipped.
    Whenever an update cannot be completed (an indefinite :math:`P_{zz}` with ``p > 1``, or a
    downdate that fails numerically), that filter keeps its prior mean and square root and the
    failure is counted: the filter never produces a NaN.

Also here: :class:`CovarianceCKF`, the plain covariance-form CKF with the same rules and the
same guard, used as the test reference.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .cubature import cubature_rule

__all__ = [
    "tria",
    "chol_update",
    "chol_downdate",
    "cubature_points",
    "sr_time_update",
    "sr_measurement_update",
    "sr_measurement_update_scalar",
    "sr_update_scalar_structured",
    "StructuredScalarUpdate",
    "rank1_factor",
    "rank1_apply",
    "ckf_measurement_update",
    "guard_pzz",
    "resolve_guard_eps",
    "DEFAULT_GUARD_EPS",
    "MeasurementUpdate",
    "SquareRootCKF",
    "CovarianceCKF",
]

#: default guard margin epsilon of algorithms.md 2.4
DEFAULT_GUARD_EPS = 0.05


# ------------------------------------------------------------------------------------------
# square-root building blocks
# ------------------------------------------------------------------------------------------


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
_BETA_MIN = 1e-12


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


# ------------------------------------------------------------------------------------------
# the guard
# ------------------------------------------------------------------------------------------


def guard_pzz(
    pzz: np.ndarray, b: np.ndarray, r: np.ndarray, eps: float | None
) -> tuple[np.ndarray, np.ndarray]:
    """Apply the guard of ``algorithms.md`` 2.4 to the innovation covariance.

    Parameters
    ----------
    pzz : numpy.ndarray, shape (B, p, p)
        Innovation covariance :math:`P_{zz}` formed with the signed weights (includes ``R``).
    b : numpy.ndarray, shape (B, p, p)
        :math:`B = P_{xz}^T P^{-1} P_{xz}` (positive semidefinite).
    r : numpy.ndarray, shape (B, p, p)
        Measurement-noise covariance ``R``.
    eps : float or None
        Margin :math:`\\varepsilon` in (0, 1); None disables the guard (returns ``pzz``).

    Returns
    -------
    pzz_guarded : numpy.ndarray, shape (B, p, p)
    fired : numpy.ndarray of bool, shape (B,)
    """
    batch = pzz.shape[0]
    if eps is None:
        return pzz, np.zeros(batch, dtype=bool)
    if not 0.0 < eps < 1.0:
        raise ValueError(f"guard eps must be in (0, 1), got {eps!r}")
    p = pzz.shape[-1]
    if p == 1:
        c = pzz[:, 0, 0] - b[:, 0, 0]
        fired = c <= eps * pzz[:, 0, 0]
        pd = pzz[:, 0, 0] > 0.0
        inflated = b[:, 0, 0] / (1.0 - eps) + np.where(pd, 0.0, r[:, 0, 0])
        new = np.where(fired, inflated, pzz[:, 0, 0])
        return new[:, None, None], fired
    lam, vec = np.linalg.eigh(pzz)
    pd = lam[:, 0] > 0.0
    out = pzz.copy()
    fired = ~pd
    for j in range(batch):
        if pd[j]:
            low = np.linalg.cholesky(pzz[j])
            li = np.linalg.inv(low)
            mu, v = np.linalg.eigh(li @ b[j] @ li.T)
            if mu[-1] >= 1.0 - eps:
                fired[j] = True
                d = np.maximum(mu / (1.0 - eps), 1.0)
                out[j] = low @ (v * d) @ v.T @ low.T
        # else: an indefinite P_zz with p > 1 cannot be repaired by inflating along B; it is
        # returned as is, and the update using it is skipped (counted as failed).
    out = 0.5 * (out + np.swapaxes(out, -1, -2))
    return out, fired


def resolve_guard_eps(guard_eps: float | str | None, weights: np.ndarray) -> float | None:
    """Resolve ``"auto"`` to :data:`DEFAULT_GUARD_EPS` for signed weights, else None.

    Parameters
    ----------
    guard_eps : float, "auto" or None
        Requested margin.
    weights : numpy.ndarray, shape (m,)
        The rule's weights.

    Returns
    -------
    float or None
    """
    if isinstance(guard_eps, str):
        if guard_eps != "auto":
            raise ValueError(
                f"guard_eps must be a float in (0, 1), 'auto' or None, not {guard_eps!r}"
            )
        return DEFAULT_GUARD_EPS if np.any(np.asarray(weights) < 0.0) else None
    if guard_eps is not None and not 0.0 < guard_eps < 1.0:
        raise ValueError(f"guard_eps must be in (0, 1), got {guard_eps!r}")
    return guard_eps


# ------------------------------------------------------------------------------------------
# measurement updates
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MeasurementUpdate:
    """Result of one measurement update of a batch of ``B`` filters.

    Attributes
    ----------
    x : numpy.ndarray, shape (B, n)
        Posterior means (the prior where ``failed``).
    s : numpy.ndarray, shape (B, n, n)
        Posterior square roots (the prior where ``failed``). For :class:`CovarianceCKF`
        this field holds the covariance ``P`` instead.
    gain : numpy.ndarray, shape (B, n, p)
        Kalman gain :math:`K = P_{xz} P_{zz}^{-1}`.
    z_hat : numpy.ndarray, shape (B, p)
        Predicted measurement :math:`\\hat z`.
    pzz : numpy.ndarray, shape (B, p, p)
        Innovation covariance used (after the guard).
    pxz : numpy.ndarray, shape (B, n, p)
        Cross covariance.
    innovation : numpy.ndarray, shape (B, p)
        Innovation used.
    guard_fired : numpy.ndarray of bool, shape (B,)
    failed : numpy.ndarray of bool, shape (B,)
        Downdate failures (prior kept).
    """

    x: np.ndarray
    s: np.ndarray
    gain: np.ndarray
    z_hat: np.ndarray
    pzz: np.ndarray
    pxz: np.ndarray
    innovation: np.ndarray
    guard_fired: np.ndarray
    failed: np.ndarray


def _as_r(r, batch: int, p: int) -> np.ndarray:
    arr = np.asarray(r, dtype=float)
    if arr.ndim == 0:
        arr = arr * np.eye(p)
    elif arr.ndim == 1:
        if arr.shape[0] == batch and p == 1:
            arr = arr[:, None, None]
        elif arr.shape[0] == p:
            arr = np.diag(arr)
        else:
            raise ValueError(f"R as a vector must have shape ({batch},) for p = 1 or ({p},)")
    if arr.shape[-2:] != (p, p):
        raise ValueError(f"R must be (p, p) = ({p}, {p}) or (B, p, p), got shape {arr.shape}")
    return np.broadcast_to(arr, (batch, p, p)).astype(float)


def _innovation(z, innovation, z_hat) -> np.ndarray:
    if (z is None) == (innovation is None):
        raise ValueError("give exactly one of z (a measurement) or innovation (a surrogate)")
    if innovation is not None:
        return np.broadcast_to(np.asarray(innovation, dtype=float), z_hat.shape)
    return np.asarray(z, dtype=float).reshape(z_hat.shape) - z_hat


def _signed_downdates(
    s: np.ndarray, dev: np.ndarray, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """tria over the positive-weight columns, then one downdate per negative weight."""
    pos = weights > 0.0
    neg = weights < 0.0
    cols = dev[:, pos, :] * np.sqrt(weights[pos])[None, :, None]
    a = np.concatenate([np.swapaxes(cols, -1, -2), s], axis=-1)
    out = tria(a)
    ok = np.ones(dev.shape[0], dtype=bool)
    for i in np.flatnonzero(neg):
        out, ok_i = chol_downdate(out, np.sqrt(-weights[i]) * dev[:, i, :])
        ok &= ok_i
    return out, ok


def sr_measurement_update(
    x: np.ndarray,
    s: np.ndarray,
    points: np.ndarray,
    z_points: np.ndarray,
    weights: np.ndarray,
    r: ArrayLike,
    *,
    z: ArrayLike | None = None,
    innovation: ArrayLike | None = None,
    guard_eps: float | None = DEFAULT_GUARD_EPS,
    method: str = "tria",
) -> MeasurementUpdate:
    """One square-root CKF measurement update of a batch of filters (pure function).

    Parameters
    ----------
    x : numpy.ndarray, shape (B, n)
        Prior means.
    s : numpy.ndarray, shape (B, n, n)
        Prior square roots (lower triangular).
    points : numpy.ndarray, shape (B, m, n)
        Cubature points :math:`X_i = x + S\\xi_i` (:func:`cubature_points`).
    z_points : numpy.ndarray, shape (B, m, p) or (B, m)
        Measurement function at the points, :math:`Z_i = h(X_i)`; (B, m) means ``p = 1``.
    weights : numpy.ndarray, shape (m,)
        Cubature weights (may be negative).
    r : float or array (p, p) / (B, p, p) / (B,) for p = 1
        Measurement-noise covariance ``R`` (units of z squared).
    z, innovation : array (B, p) or (B,), keyword-only
        Either the measurement (the innovation is then ``z - z_hat``) or a signed surrogate
        innovation; exactly one must be given.
    guard_eps : float or None
        Guard margin of 2.4; None disables the guard.
    method : {"tria", "rank1"}
        Square-root form of the posterior (see the module docstring). ``"rank1"`` needs
        ``p = 1``.

    Returns
    -------
    MeasurementUpdate
    """
    if method not in ("tria", "rank1"):
        raise ValueError(f"unknown method {method!r}; accepted: 'tria', 'rank1'")
    zp = np.asarray(z_points, dtype=float)
    if zp.ndim == 2:
        zp = zp[..., None]
    batch, _, p = zp.shape
    if method == "rank1" and p != 1:
        raise ValueError(f"method 'rank1' needs a scalar measurement, got p = {p}")
    w = np.asarray(weights, dtype=float)
    rr = _as_r(r, batch, p)
    z_hat = np.einsum("m,bmp->bp", w, zp)
    zdev = zp - z_hat[:, None, :]
    xdev = points - x[:, None, :]
    pzz = np.einsum("m,bmp,bmq->bpq", w, zdev, zdev) + rr
    pxz = np.einsum("m,bmn,bmp->bnp", w, xdev, zdev)
    a = np.linalg.solve(s, pxz)  # S^{-1} P_xz
    bmat = np.swapaxes(a, -1, -2) @ a
    pzz_g, fired = guard_pzz(pzz, bmat, rr, guard_eps)
    pzz_ok = np.linalg.eigvalsh(pzz_g)[:, 0] > 0.0
    pzz_g = np.where(pzz_ok[:, None, None], pzz_g, np.eye(p))
    gain = np.swapaxes(np.linalg.solve(pzz_g, np.swapaxes(pxz, -1, -2)), -1, -2)
    nu = _innovation(z, innovation, z_hat)
    x_new = x + np.einsum("bnp,bp->bn", gain, nu)
    if method == "rank1":
        v = gain[..., 0] * np.sqrt(np.maximum(pzz_g[:, 0, 0], 0.0))[:, None]
        s_new, ok = chol_downdate(s, v)
        ok &= pzz_ok
    else:
        r_eff = pzz_g - (pzz - rr)  # = R, or R inflated by the guard
        r_eff = 0.5 * (r_eff + np.swapaxes(r_eff, -1, -2))
        r_ok = np.linalg.eigvalsh(r_eff)[:, 0] > 0.0
        s_r = np.linalg.cholesky(np.where(r_ok[:, None, None], r_eff, np.eye(p)))
        dev = xdev - np.einsum("bnp,bmp->bmn", gain, zdev)
        # tria([sqrt(W+) d, K S_R]) then downdates for W < 0
        s_new, ok = _signed_downdates(gain @ s_r, dev, w)
        ok &= pzz_ok & r_ok & np.all(np.isfinite(s_new), axis=(-2, -1))
    failed = ~ok
    x_new = np.where(failed[:, None], x, x_new)
    s_new = np.where(failed[:, None, None], s, s_new)
    return MeasurementUpdate(x_new, s_new, gain, z_hat, pzz_g, pxz, nu, fired, failed)


def sr_measurement_update_scalar(
    x: np.ndarray,
    s: np.ndarray,
    points: np.ndarray,
    u_points: np.ndarray,
    weights: np.ndarray,
    r: np.ndarray,
    innovation: np.ndarray,
    guard_eps: float | None = DEFAULT_GUARD_EPS,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Fast path of :func:`sr_measurement_update` for a scalar measurement, ``"rank1"`` form.

    Same mathematics, fewer array operations (used by the controllers at every sample).

    Parameters
    ----------
    x : numpy.ndarray, shape (B, n)
    s : numpy.ndarray, shape (B, n, n)
    points : numpy.ndarray, shape (B, m, n)
    u_points : numpy.ndarray, shape (B, m)
        Scalar measurement function at the points.
    weights : numpy.ndarray, shape (m,)
    r : numpy.ndarray, shape (B,)
        Measurement-noise variances ``R`` (units of the measurement squared).
    innovation : numpy.ndarray, shape (B,)
        Innovation or signed surrogate.
    guard_eps : float or None

    Returns
    -------
    x_new, s_new : posterior means (B, n) and square roots (B, n, n)
    u_hat : numpy.ndarray, shape (B,)
        Predicted measurement.
    pzz : numpy.ndarray, shape (B,)
        Innovation variance used (after the guard).
    guard_fired, failed : numpy.ndarray of bool, shape (B,)
    """
    u_hat = u_points @ weights
    udev = u_points - u_hat[:, None]
    wu = udev * weights
    pzz = np.einsum("bm,bm->b", wu, udev) + r
    pxz = np.einsum("bm,bmn->bn", wu, points) - x * wu.sum(axis=1)[:, None]
    a = np.linalg.solve(s, pxz[..., None])[..., 0]  # S^{-1} P_xz
    b = np.einsum("bn,bn->b", a, a)
    if guard_eps is None:
        fired = np.zeros(x.shape[0], dtype=bool)
    else:
        fired = pzz - b <= guard_eps * pzz
        if fired.any():
            inflated = b / (1.0 - guard_eps) + np.where(pzz > 0.0, 0.0, r)
            pzz = np.where(fired, inflated, pzz)
    gain = pxz / pzz[:, None]
    # downdate with v = K sqrt(Pzz): S^{-1} v = a / sqrt(Pzz)
    aa = a / np.sqrt(np.abs(pzz))[:, None]
    s_new, ok = rank1_apply(s, aa, -1.0)
    ok &= pzz > 0.0
    x_new = x + gain * innovation[:, None]
    if not ok.all():
        x_new = np.where(ok[:, None], x_new, x)
        s_new = np.where(ok[:, None, None], s_new, s)
    return x_new, s_new, u_hat, pzz, fired, ~ok


def sr_update_scalar_structured(
    x: np.ndarray,
    s: np.ndarray,
    xi: np.ndarray,
    weights: np.ndarray,
    u_points: np.ndarray,
    r: np.ndarray,
    innovation: np.ndarray,
    guard_eps: float | None = DEFAULT_GUARD_EPS,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`sr_measurement_update_scalar` for points generated as :math:`X_i = x + S\\xi_i`.

    For such points :math:`S^{-1}P_{xz} = \\sum_i W_i\\xi_i(U_i - \\hat u) =: a`, so no
    triangular solve is needed: :math:`P_{xz} = S a`, the guard's
    :math:`P_{xz}^T P^{-1} P_{xz} = a^T a`, and the downdate vector in whitened coordinates is
    :math:`a/\\sqrt{P_{zz}}`. Same results to round-off, fewer operations.

    Parameters
    ----------
    x : numpy.ndarray, shape (B, n)
    s : numpy.ndarray, shape (B, n, n)
    xi : numpy.ndarray, shape (m, n)
        Unit points that generated the points at which ``u_points`` was evaluated.
    weights : numpy.ndarray, shape (m,)
    u_points : numpy.ndarray, shape (B, m)
    r : numpy.ndarray, shape (B,)
        Measurement-noise variances (units of u squared).
    innovation : numpy.ndarray, shape (B,)
    guard_eps : float or None

    Returns
    -------
    x_new, s_new, u_hat, pzz, guard_fired, failed
        As :func:`sr_measurement_update_scalar`;
    a : numpy.ndarray, shape (B, n)
        :math:`S^{-1} P_{xz}`; the statistical-linearisation gradient is
        :math:`P^{-1}P_{xz} = S^{-T} a`.
    """
    u_hat = u_points @ weights
    udev = u_points - u_hat[:, None]
    wu = udev * weights
    pzz = (udev * udev) @ weights + r
    a = wu @ xi
    b = (a * a) @ _masks(a.shape[-1])[0][:, -1]  # sum of squares
    if guard_eps is None:
        fired = np.zeros(x.shape[0], dtype=bool)
    else:
        fired = pzz - b <= guard_eps * pzz
        if fired.any():
            inflated = b / (1.0 - guard_eps) + np.where(pzz > 0.0, 0.0, r)
            pzz = np.where(fired, inflated, pzz)
    pos = pzz > 0.0
    if not pos.all():  # only reachable without the guard
        pzz = np.where(pos, pzz, 1.0)
    s_new, ok = rank1_apply(s, a * (1.0 / np.sqrt(pzz))[:, None], -1.0)
    ok &= pos
    pxz = (s @ a[:, :, None])[:, :, 0]
    x_new = x + pxz * (innovation / pzz)[:, None]
    if not ok.all():
        x_new = np.where(ok[:, None], x_new, x)
        s_new = np.where(ok[:, None, None], s_new, s)
    return x_new, s_new, u_hat, pzz, fired, ~ok, a


class StructuredScalarUpdate:
    """:func:`sr_update_scalar_structured` with its constants precomputed for one rule.

    The hot path of the controllers: for a batch of points :math:`X_i = x + S\\xi_i` and a
    scalar measurement it splits the update into :meth:`statistics` (from the points' values
    only) and :meth:`update`, and uses for symmetric rules (:math:`\\sum_i W_i\\xi_i = 0`, true
    of all three rules) :math:`a = \\sum_i W_i\\xi_i U_i` (one product with the precomputed
    matrix :math:`[W, W\\xi]`). The rank-one downdate is :math:`S L` with the closed-form
    factor ``L`` of :func:`rank1_factor`. Same mathematics as
    :func:`sr_update_scalar_structured`; results agree to round-off.

    Parameters
    ----------
    xi : numpy.ndarray, shape (m, n)
        Unit points of the rule.
    weights : numpy.ndarray, shape (m,)
        Its weights.
    guard_eps : float or None
        Guard margin (None: no guard).
    """

    def __init__(self, xi: np.ndarray, weights: np.ndarray, guard_eps: float | None) -> None:
        xi = np.asarray(xi, dtype=float)
        w = np.ascontiguousarray(weights, dtype=float)
        m, n = xi.shape
        if w.shape != (m,):
            raise ValueError(f"weights must have shape ({m},), got {w.shape}")
        if not np.allclose(w @ xi, 0.0, atol=1e-12):
            raise ValueError("StructuredScalarUpdate needs a symmetric rule (sum W xi = 0)")
        if guard_eps is not None and not 0.0 < guard_eps < 1.0:
            raise ValueError(f"guard eps must be in (0, 1), got {guard_eps!r}")
        self.n, self.guard_eps = n, guard_eps
        self.weights = w
        self.w_wxi = np.ascontiguousarray(np.column_stack([w, w[:, None] * xi]))
        upper, strict, _ = _masks(n)
        self._cumsum = upper  # a2 @ upper = cumsum(a2)
        self._low_mask = -strict.T  # sigma = -1 on the strictly lower part
        self._one = np.array(1.0)
        self._ones = np.ones(n)
        self._eps = None if guard_eps is None else np.array(guard_eps)
        for arr in (self.weights, self.w_wxi):
            arr.setflags(write=False)

    def statistics(self, u_points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:math:`\\hat u`, the weighted spread :math:`\\sum W_i(U_i-\\hat u)^2` and ``a``.

        Parameters
        ----------
        u_points : numpy.ndarray, shape (B, m)

        Returns
        -------
        u_hat, spread : numpy.ndarray, shape (B,)
        a : numpy.ndarray, shape (B, n)
            :math:`S^{-1}P_{xz}`.
        """
        ua = u_points @ self.w_wxi
        u_hat = ua[:, 0]
        udev = u_points - u_hat[:, None]
        return u_hat, (udev * udev) @ self.weights, ua[:, 1:]

    def update(
        self,
        x: np.ndarray,
        s: np.ndarray,
        a: np.ndarray,
        pzz: np.ndarray,
        r: np.ndarray,
        innovation: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Guard, gain, mean update and rank-one downdate (pure).

        Parameters
        ----------
        x, s : prior means (B, n) and square roots (B, n, n)
        a : numpy.ndarray, shape (B, n)
            From :meth:`statistics`.
        pzz : numpy.ndarray, shape (B,)
            Innovation variance before the guard (spread + R).
        r : numpy.ndarray, shape (B,)
            Measurement-noise variances (for the guard's indefinite case).
        innovation : numpy.ndarray, shape (B,)

        Returns
        -------
        x_new, s_new, pzz, guard_fired, failed
            As :func:`sr_update_scalar_structured` (failed filters keep their prior).
        """
        aa = a * a
        b = aa @ self._ones  # sum of squares
        eps = self.guard_eps
        if eps is None:
            fired = np.zeros(x.shape[0], dtype=bool)
        else:
            fired = pzz - b <= self._eps * pzz
            if any(fired.tolist()):
                inflated = b / (1.0 - eps) + np.where(pzz > 0.0, 0.0, r)
                pzz = np.where(fired, inflated, pzz)
        pos = None  # None: all positive (always, with the guard)
        if not all(v > 0.0 for v in pzz.tolist()):
            pos = pzz > 0.0
            pzz = np.where(pos, pzz, 1.0)
        # whitened downdate vector aw = a / sqrt(Pzz); beta_j = 1 - sum_{i<=j} aw_i^2
        aw = a * (self._one / np.sqrt(pzz))[:, None]
        a2 = aw * aw
        beta = self._one - a2 @ self._cumsum
        ok = None  # None: every downdate exists
        if not all(v > _BETA_MIN for v in beta[:, -1].tolist()):
            ok = beta[:, -1] > _BETA_MIN
            aw = aw * ok[:, None]
            a2 = aw * aw
            beta = self._one - a2 @ self._cumsum
        root = np.sqrt((beta + a2) * beta)  # sqrt(beta_{j-1} beta_j)
        low = aw[:, :, None] * (aw / root)[:, None, :]
        low *= self._low_mask
        low.reshape(low.shape[0], -1)[:, :: self.n + 1] = beta / root
        s_new = s @ low
        pxz = (s @ a[:, :, None])[:, :, 0]
        x_new = x + pxz * (innovation / pzz)[:, None]
        if ok is None and pos is None:
            return x_new, s_new, pzz, fired, np.zeros(x.shape[0], dtype=bool)
        if ok is None:
            ok = pos
        elif pos is not None:
            ok = ok & pos
        x_new = np.where(ok[:, None], x_new, x)
        s_new = np.where(ok[:, None, None], s_new, s)
        failed = ~ok
        return x_new, s_new, pzz, fired, failed


def ckf_measurement_update(
    x: np.ndarray,
    p_cov: np.ndarray,
    xi: np.ndarray,
    weights: np.ndarray,
    h: Callable[[np.ndarray], np.ndarray],
    r: ArrayLike,
    *,
    z: ArrayLike | None = None,
    innovation: ArrayLike | None = None,
    guard_eps: float | None = DEFAULT_GUARD_EPS,
) -> MeasurementUpdate:
    """Covariance-form CKF measurement update (the reference for the square-root filter).

    Parameters
    ----------
    x : numpy.ndarray, shape (B, n)
    p_cov : numpy.ndarray, shape (B, n, n)
        Prior covariances (symmetric positive definite).
    xi, weights : unit points (m, n) and weights (m,) of a rule.
    h : callable
        ``h(points)`` with points (B, m, n) returning (B, m, p) or (B, m).
    r, z, innovation, guard_eps : as in :func:`sr_measurement_update`.

    Returns
    -------
    MeasurementUpdate
        With the posterior covariance in the ``s`` field. ``failed`` is True where the
        posterior is not positive definite (the prior is then kept).
    """
    s = np.linalg.cholesky(p_cov)
    pts = cubature_points(x, s, xi)
    zp = np.asarray(h(pts), dtype=float)
    if zp.ndim == 2:
        zp = zp[..., None]
    batch, _, p = zp.shape
    w = np.asarray(weights, dtype=float)
    rr = _as_r(r, batch, p)
    z_hat = np.einsum("m,bmp->bp", w, zp)
    zdev = zp - z_hat[:, None, :]
    xdev = pts - x[:, None, :]
    pzz = np.einsum("m,bmp,bmq->bpq", w, zdev, zdev) + rr
    pxz = np.einsum("m,bmn,bmp->bnp", w, xdev, zdev)
    bmat = np.swapaxes(pxz, -1, -2) @ np.linalg.solve(p_cov, pxz)
    pzz_g, fired = guard_pzz(pzz, bmat, rr, guard_eps)
    pzz_ok = np.linalg.eigvalsh(pzz_g)[:, 0] > 0.0
    pzz_g = np.where(pzz_ok[:, None, None], pzz_g, np.eye(p))
    gain = np.swapaxes(np.linalg.solve(pzz_g, np.swapaxes(pxz, -1, -2)), -1, -2)
    nu = _innovation(z, innovation, z_hat)
    x_new = x + np.einsum("bnp,bp->bn", gain, nu)
    p_new = p_cov - gain @ pzz_g @ np.swapaxes(gain, -1, -2)
    p_new = 0.5 * (p_new + np.swapaxes(p_new, -1, -2))
    ok = pzz_ok & (np.linalg.eigvalsh(p_new)[:, 0] > 0.0)
    x_new = np.where(ok[:, None], x_new, x)
    p_new = np.where(ok[:, None, None], p_new, p_cov)
    return MeasurementUpdate(x_new, p_new, gain, z_hat, pzz_g, pxz, nu, fired, ~ok)


# ------------------------------------------------------------------------------------------
# stateful filters
# ------------------------------------------------------------------------------------------


def _initial_sqrt(n: int, batch: int, p0, s0) -> np.ndarray:
    if (p0 is None) == (s0 is None):
        raise ValueError("give exactly one of P0 (a covariance) or S0 (its square root)")
    if s0 is not None:
        arr = np.asarray(s0, dtype=float)
        if arr.ndim == 0:
            arr = arr * np.eye(n)
        if arr.shape[-2:] != (n, n):
            raise ValueError(f"S0 must be a scalar, ({n}, {n}) or (B, {n}, {n}); got {arr.shape}")
        out = np.broadcast_to(arr, (batch, n, n)).copy()
        if not np.allclose(out, np.tril(out)):
            raise ValueError("S0 must be lower triangular")
        return out
    arr = np.asarray(p0, dtype=float)
    if arr.ndim == 0:
        if arr <= 0:
            raise ValueError(f"P0 must be positive, got {float(arr)!r}")
        arr = arr * np.eye(n)
    elif arr.ndim == 1:
        if arr.shape != (n,) or np.any(arr <= 0):
            raise ValueError(f"P0 as a vector must have shape ({n},) and be > 0")
        arr = np.diag(arr)
    if arr.shape[-2:] != (n, n):
        raise ValueError(f"P0 must be a scalar, ({n},), ({n}, {n}) or (B, {n}, {n})")
    return np.linalg.cholesky(np.broadcast_to(arr, (batch, n, n))).copy()


class SquareRootCKF:
    """A batch of ``B`` independent square-root CKFs for random-walk parameter vectors.

    Parameters
    ----------
    rule : {"ckf3", "jia5", "stroud53"}
        Cubature rule (:func:`~nnpid_cosim.estimation.cubature.cubature_rule`).
    x0 : array_like, shape (n,) or (B, n)
        Initial means (units of the parameters).
    batch : int
        Number of independent filters ``B`` (>= 1); ``x0`` of shape (n,) is broadcast.
    P0, S0 : float, array (n,), (n, n) or (B, n, n), keyword-only
        Initial covariance (a scalar or vector means diagonal) or its lower square root;
        exactly one.
    sqrt_q : None, float, (n,), (n, n) or (B, n, n)
        Square root of the random-walk covariance ``Q`` per step (see
        :func:`sr_time_update`); None means ``Q = 0``.
    guard_eps : float, "auto" or None
        Guard margin of ``algorithms.md`` 2.4; "auto" (default) means 0.05 when the rule has
        negative weights and no guard otherwise (with positive weights the posterior is
        positive definite by construction); None disables it.
    method : {"rank1", "tria"}
        Square-root posterior form; "rank1" needs scalar measurements.

    Attributes
    ----------
    x : numpy.ndarray, shape (B, n)
    S : numpy.ndarray, shape (B, n, n)
    guard_events, downdate_failures : numpy.ndarray of int, shape (B,)
        Counters of guard firings and of failed downdates (prior kept) per filter.
    n_updates : int
        Number of measurement updates done.
    """

    def __init__(
        self,
        rule: str,
        x0: ArrayLike,
        *,
        batch: int = 1,
        P0: ArrayLike | None = None,
        S0: ArrayLike | None = None,
        sqrt_q: ArrayLike | None = None,
        guard_eps: float | str | None = "auto",
        method: str = "tria",
    ) -> None:
        x0 = np.asarray(x0, dtype=float)
        n = x0.shape[-1]
        if batch < 1:
            raise ValueError(f"batch must be >= 1, got {batch!r}")
        if method not in ("tria", "rank1"):
            raise ValueError(f"unknown method {method!r}; accepted: 'tria', 'rank1'")
        self.rule = rule
        self.xi, self.weights = cubature_rule(rule, n)
        self.n = n
        self.batch = batch
        self.x = np.broadcast_to(x0, (batch, n)).copy()
        self.S = _initial_sqrt(n, batch, P0, S0)
        self.sqrt_q = _as_sqrt_q(sqrt_q, n)
        self.guard_eps = resolve_guard_eps(guard_eps, self.weights)
        self.method = method
        self.guard_events = np.zeros(batch, dtype=np.int64)
        self.downdate_failures = np.zeros(batch, dtype=np.int64)
        self.n_updates = 0

    @property
    def P(self) -> np.ndarray:
        """Covariances :math:`S S^T`, shape (B, n, n)."""
        return self.S @ np.swapaxes(self.S, -1, -2)

    def predict(self) -> None:
        """Random-walk time update (mean unchanged, ``S <- tria([S, S_Q])``)."""
        self.S = sr_time_update(self.S, self.sqrt_q)

    def points(self) -> np.ndarray:
        """Cubature points at the current mean and square root, shape (B, m, n)."""
        return cubature_points(self.x, self.S, self.xi)

    def update(
        self,
        h: Callable[[np.ndarray], np.ndarray],
        r: ArrayLike,
        *,
        z: ArrayLike | None = None,
        innovation: ArrayLike | None = None,
    ) -> MeasurementUpdate:
        """Measurement update with the measurement function ``h`` and commit it.

        Parameters
        ----------
        h : callable
            ``h(points)`` with points (B, m, n), returning (B, m, p) or (B, m).
        r : float or array
            Measurement-noise covariance ``R`` (see :func:`sr_measurement_update`).
        z, innovation : array, keyword-only
            The measurement or a surrogate innovation (exactly one).

        Returns
        -------
        MeasurementUpdate
        """
        pts = self.points()
        res = sr_measurement_update(
            self.x,
            self.S,
            pts,
            h(pts),
            self.weights,
            r,
            z=z,
            innovation=innovation,
            guard_eps=self.guard_eps,
            method=self.method,
        )
        self.x, self.S = res.x, res.s
        self.guard_events += res.guard_fired
        self.downdate_failures += res.failed
        self.n_updates += 1
        return res


class CovarianceCKF:
    """Covariance-form CKF with the same rules and guard (test reference).

    Parameters are those of :class:`SquareRootCKF` except that ``sqrt_q`` is still the square
    root of ``Q`` (so that both filters are configured identically) and there is no
    ``method``. Attributes: ``x`` (B, n), ``P`` (B, n, n), ``guard_events``,
    ``downdate_failures`` (here: updates whose posterior was not positive definite).
    """

    def __init__(
        self,
        rule: str,
        x0: ArrayLike,
        *,
        batch: int = 1,
        P0: ArrayLike | None = None,
        S0: ArrayLike | None = None,
        sqrt_q: ArrayLike | None = None,
        guard_eps: float | str | None = "auto",
    ) -> None:
        x0 = np.asarray(x0, dtype=float)
        n = x0.shape[-1]
        self.rule = rule
        self.xi, self.weights = cubature_rule(rule, n)
        self.n = n
        self.batch = batch
        self.x = np.broadcast_to(x0, (batch, n)).copy()
        s = _initial_sqrt(n, batch, P0, S0)
        self.P = s @ np.swapaxes(s, -1, -2)
        sq = _as_sqrt_q(sqrt_q, n)
        self.Q = None if sq is None else sq @ np.swapaxes(sq, -1, -2)
        self.guard_eps = resolve_guard_eps(guard_eps, self.weights)
        self.guard_events = np.zeros(batch, dtype=np.int64)
        self.downdate_failures = np.zeros(batch, dtype=np.int64)
        self.n_updates = 0

    def predict(self) -> None:
        """Random-walk time update ``P <- P + Q``."""
        if self.Q is not None:
            self.P = self.P + self.Q

    def update(
        self,
        h: Callable[[np.ndarray], np.ndarray],
        r: ArrayLike,
        *,
        z: ArrayLike | None = None,
        innovation: ArrayLike | None = None,
    ) -> MeasurementUpdate:
        """Measurement update (see :func:`ckf_measurement_update`) and commit it."""
        res = ckf_measurement_update(
            self.x,
            self.P,
            self.xi,
            self.weights,
            h,
            r,
            z=z,
            innovation=innovation,
            guard_eps=self.guard_eps,
        )
        self.x, self.P = res.x, res.s
        self.guard_events += res.guard_fired
        self.downdate_failures += res.failed
        self.n_updates += 1
        return res
