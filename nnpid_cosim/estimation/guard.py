"""The guard of the square-root CKF for cubature rules with negative weights.

``docs/algorithms.md`` 2.4. The posterior is positive definite iff
:math:`C = P_{zz} - P_{xz}^T P^{-1} P_{xz} \\succ 0`; with negative cubature weights this can
fail. For a scalar measurement the guard fires when :math:`C \\le \\varepsilon P_{zz}` and
then sets :math:`P_{zz} \\leftarrow B/(1 - \\varepsilon)` with
:math:`B = P_{xz}^T P^{-1} P_{xz}` (a local inflation of ``R``); if :math:`P_{zz}` itself is
not positive, ``R`` is added so that the result stays positive when :math:`P_{xz} = 0`. For
``p > 1`` measurements it fires unless :math:`P_{zz} \\succ 0` and every eigenvalue
:math:`\\mu` of :math:`L^{-1} B L^{-T}` (:math:`P_{zz} = L L^T`) is below
:math:`1 - \\varepsilon`, and then scales the offending eigen-directions to
:math:`\\mu/(1-\\varepsilon)`. The CasADi form of the scalar guard is
:func:`nnpid_cosim.controllers.laws.symbolic.guard_scalar`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DEFAULT_GUARD_EPS", "guard_scalar", "guard_pzz", "resolve_guard_eps"]

#: default guard margin epsilon of docs/algorithms.md 2.4
DEFAULT_GUARD_EPS = 0.05


def guard_scalar(
    pzz: np.ndarray, b: np.ndarray, r: np.ndarray, eps: float | None
) -> tuple[np.ndarray, np.ndarray]:
    """The guard for scalar measurements of a batch of filters.

    Parameters
    ----------
    pzz : numpy.ndarray, shape (B,)
        Innovation variance :math:`P_{zz}` formed with the signed weights (includes ``R``).
    b : numpy.ndarray, shape (B,)
        :math:`B = P_{xz}^T P^{-1} P_{xz} \\ge 0`.
    r : numpy.ndarray, shape (B,)
        Measurement-noise variance ``R``.
    eps : float or None
        Margin :math:`\\varepsilon` in (0, 1); None disables the guard.

    Returns
    -------
    pzz_guarded : numpy.ndarray, shape (B,)
        :math:`B/(1-\\varepsilon)` (+ ``R`` where :math:`P_{zz} \\le 0`) where fired,
        else ``pzz``.
    fired : numpy.ndarray of bool, shape (B,)
        Where :math:`P_{zz} - B \\le \\varepsilon P_{zz}`.
    """
    pzz = np.asarray(pzz, dtype=float)
    if eps is None:
        return pzz, np.zeros(pzz.shape, dtype=bool)
    if not 0.0 < eps < 1.0:
        raise ValueError(f"guard eps must be in (0, 1), got {eps!r}")
    fired = pzz - b <= eps * pzz
    inflated = b / (1.0 - eps) + np.where(pzz > 0.0, 0.0, r)
    return np.where(fired, inflated, pzz), fired


def guard_pzz(
    pzz: np.ndarray, b: np.ndarray, r: np.ndarray, eps: float | None
) -> tuple[np.ndarray, np.ndarray]:
    """Apply the guard of ``docs/algorithms.md`` 2.4 to the innovation covariance.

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
        new, fired = guard_scalar(pzz[:, 0, 0], b[:, 0, 0], r[:, 0, 0], eps)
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
