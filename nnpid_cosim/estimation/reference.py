"""The covariance-form CKF: the plain reference the square-root filter is tested against.

:func:`ckf_measurement_update` and :class:`CovarianceCKF` do the update of
:mod:`~nnpid_cosim.estimation.updates` on :math:`P` itself (no square roots), with the same
rules and the same guard.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from .algebra import _as_sqrt_q, cubature_points
from .cubature import cubature_rule
from .guard import DEFAULT_GUARD_EPS, guard_pzz, resolve_guard_eps
from .updates import MeasurementUpdate, _as_r, _initial_sqrt, _innovation

__all__ = ["ckf_measurement_update", "CovarianceCKF"]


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
