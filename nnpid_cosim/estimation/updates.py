"""Square-root CKF measurement updates and the stateful filter :class:`SquareRootCKF`.

Measurement update (``docs/algorithms.md`` 2.2, 2.3): points :math:`X_i = \\hat x + S\\xi_i`,
:math:`Z_i = h(X_i)`, :math:`\\hat z = \\sum W_i Z_i`,
:math:`P_{zz} = \\sum W_i (Z_i - \\hat z)(Z_i - \\hat z)^T + R`,
:math:`P_{xz} = \\sum W_i (X_i - \\hat x)(Z_i - \\hat z)^T`, :math:`K = P_{xz} P_{zz}^{-1}`,
:math:`\\hat x^+ = \\hat x + K\\nu` (``nu`` the innovation or a signed surrogate) and
:math:`P^+ = P - K P_{zz} K^T` in square-root form, ``"tria"`` (Joseph-like, split into a QR
over the positive weights and one downdate per negative weight) or ``"rank1"`` (scalar
measurements: one rank-one downdate :math:`S^+ = \\mathrm{chol}_-(S, K\\sqrt{P_{zz}})`,
protected by the guard). A failed update keeps the prior and is counted: the filter never
produces a NaN.

:func:`sr_update_scalar_structured` is the controllers' form for points generated as
:math:`X_i = x + S\\xi_i`: :math:`S^{-1}P_{xz} = \\sum W_i (U_i - \\hat u)\\xi_i`, so no
triangular solve is needed. The controllers' CasADi laws compute the same update
(:func:`nnpid_cosim.controllers.laws.symbolic.structured_scalar_update`); the tests' numpy
oracles of the controllers use this one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..errors import check_choice
from .algebra import (
    _as_sqrt_q,
    _masks,
    chol_downdate,
    cubature_points,
    rank1_apply,
    sr_time_update,
    tria,
)
from .cubature import cubature_rule
from .guard import DEFAULT_GUARD_EPS, guard_pzz, guard_scalar, resolve_guard_eps

__all__ = [
    "MeasurementUpdate",
    "sr_measurement_update",
    "sr_update_scalar_structured",
    "SquareRootCKF",
]

#: The square-root covariance updates (``method``): a QR (``"tria"``) or rank-1 downdates.
METHODS: tuple[str, ...] = ("tria", "rank1")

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
    check_choice("method", method, METHODS, quote=True)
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
    """Scalar ``"rank1"`` :func:`sr_measurement_update` for points :math:`X_i = x + S\\xi_i`.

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
    x_new, s_new : posterior means (B, n) and square roots (B, n, n)
    u_hat : numpy.ndarray, shape (B,)
        Predicted measurement.
    pzz : numpy.ndarray, shape (B,)
        Innovation variance used (after the guard).
    guard_fired, failed : numpy.ndarray of bool, shape (B,)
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
    pzz, fired = guard_scalar(pzz, b, r, guard_eps)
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
        Guard margin of ``docs/algorithms.md`` 2.4; "auto" (default) means 0.05 when the rule has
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
        check_choice("method", method, METHODS, quote=True)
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
