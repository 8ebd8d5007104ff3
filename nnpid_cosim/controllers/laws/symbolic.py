"""CasADi building blocks of the control laws: one joint, scalars and small matrices in SX.

Everything here is written for one joint with ``casadi.SX`` scalars, so that the generated C
is straight-line code with ``if_else`` selections (the C ternary) and needs only ``math.h``.
Two properties of the generated code shape these helpers:

* ``fmin``/``fmax`` in C return the other argument when one is NaN, so a plain saturation
  would turn a NaN measurement into a finite command. :func:`clip` therefore passes a NaN
  through (NaN in, NaN out, as ``numpy.clip``), so the master's non-finite check sees it.
* ``if_else`` evaluates both branches. A branch that would take the square root of a
  negative number (a failed downdate) must have its argument guarded, not only its result
  discarded (see :func:`downdate_factor`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from nnpid_cosim.estimation.algebra import BETA_MIN

__all__ = [
    "clip",
    "matmul",
    "cholesky",
    "lower_solve_transposed",
    "guard_scalar",
    "downdate_factor",
    "scalar_statistics",
    "structured_scalar_update",
    "activation",
    "activation_derivative",
    "BETA_MIN",
]


def clip(v: ca.SX, lo, hi) -> ca.SX:
    """:math:`\\min(\\max(v, lo), hi)`, NaN passed through (NaN in, NaN out)."""
    return ca.if_else(ca.fabs(v) <= np.inf, ca.fmin(ca.fmax(v, lo), hi), v)


def matmul(a: list[list], b: list[list]) -> list[list]:
    """Product of two matrices given as nested lists of SX scalars (zeros skipped)."""
    rows, inner, cols = len(a), len(b), len(b[0])
    out = []
    for i in range(rows):
        row = []
        for j in range(cols):
            terms = [a[i][k] * b[k][j] for k in range(inner) if not _zero(a[i][k], b[k][j])]
            row.append(_sum(terms))
        out.append(row)
    return out


def _zero(*values) -> bool:
    return any(isinstance(v, (int, float)) and v == 0.0 for v in values) or any(
        isinstance(v, ca.SX) and v.is_zero() for v in values
    )


def _sum(terms: list) -> ca.SX:
    total = ca.SX(0.0)
    for i, t in enumerate(terms):
        total = t if i == 0 else total + t
    return total


def cholesky(a: list[list]) -> list[list]:
    """Lower Cholesky factor :math:`L` of a symmetric matrix (nested lists, lower part used).

    :math:`L_{jj} = \\sqrt{A_{jj} - \\sum_{k<j} L_{jk}^2}`,
    :math:`L_{ij} = (A_{ij} - \\sum_{k<j} L_{ik}L_{jk})/L_{jj}` for ``i > j`` (the order of
    LAPACK's ``dpotrf``). The caller guarantees positive definiteness.
    """
    n = len(a)
    low = [[ca.SX(0.0) for _ in range(n)] for _ in range(n)]
    for j in range(n):
        acc = a[j][j]
        for k in range(j):
            acc = acc - low[j][k] * low[j][k]
        low[j][j] = ca.sqrt(acc)
        for i in range(j + 1, n):
            acc = a[i][j]
            for k in range(j):
                acc = acc - low[i][k] * low[j][k]
            low[i][j] = acc / low[j][j]
    return low


def lower_solve_transposed(low: list[list], b: list) -> list:
    """:math:`x = L^{-T} b` for a lower-triangular ``L`` (back substitution)."""
    n = len(b)
    x = [ca.SX(0.0)] * n
    for i in reversed(range(n)):
        acc = b[i]
        for k in range(i + 1, n):
            acc = acc - low[k][i] * x[k]
        x[i] = acc / low[i][i]
    return x


def guard_scalar(pzz, b, r, eps) -> tuple[ca.SX, ca.SX]:
    """The guard of a scalar measurement update (``docs/algorithms.md`` 2.4).

    Fires when :math:`C = P_{zz} - B \\le \\varepsilon P_{zz}` with
    :math:`B = P_{xz}^T P^{-1} P_{xz}`, and then sets
    :math:`P_{zz} \\leftarrow B/(1-\\varepsilon)` (plus ``R`` if :math:`P_{zz} \\le 0`).
    Returns (guarded P_zz, fired as 0/1).
    """
    fired = pzz - b <= eps * pzz
    inflated = b / (1.0 - eps) + ca.if_else(pzz > 0.0, 0.0, r)
    return ca.if_else(fired, inflated, pzz), fired


def downdate_factor(aw: list) -> tuple[list[list], ca.SX]:
    """Closed-form Cholesky factor ``L`` of :math:`I - a a^T` and whether it exists.

    :math:`\\beta_j = 1 - \\sum_{i\\le j} a_i^2`; the factor exists iff
    :math:`\\beta_n > 10^{-12}`. Where it does not, ``a`` is replaced by 0 *before* the square
    roots (so no square root of a negative number is ever taken) and ``L = I`` exactly.
    :math:`L_{jj} = \\beta_j/\\sqrt{\\beta_{j-1}\\beta_j}`,
    :math:`L_{ij} = -a_i a_j/\\sqrt{\\beta_{j-1}\\beta_j}` for ``i > j``.
    """
    n = len(aw)
    acc = ca.SX(0.0)
    for i in range(n):
        acc = acc + aw[i] * aw[i]
    ok = 1.0 - acc > BETA_MIN
    a = [ca.if_else(ok, v, 0.0) for v in aw]
    a2 = [v * v for v in a]
    beta, run = [], ca.SX(1.0)
    for j in range(n):
        run = run - a2[j]
        beta.append(run)
    low = [[ca.SX(0.0) for _ in range(n)] for _ in range(n)]
    for j in range(n):
        root = ca.sqrt((beta[j] + a2[j]) * beta[j])
        low[j][j] = beta[j] / root
        scaled = a[j] / root
        for i in range(j + 1, n):
            low[i][j] = -(a[i] * scaled)
    return low, ok


def scalar_statistics(u_points: list, weights: np.ndarray) -> dict:
    """:math:`\\hat u = \\sum W_i U_i` and the spread :math:`\\sum W_i (U_i - \\hat u)^2`."""
    m = len(u_points)
    u_hat = _sum([float(weights[i]) * u_points[i] for i in range(m)])
    udev = [u_points[i] - u_hat for i in range(m)]
    spread = _sum([(udev[i] * udev[i]) * float(weights[i]) for i in range(m)])
    return {"u_hat": u_hat, "udev": udev, "spread": spread}


def structured_scalar_update(
    w: list, s: list[list], xi: np.ndarray, weights: np.ndarray, u_points: list, r, nu, eps
) -> dict:
    """SRCKF measurement update of one joint for points :math:`X_i = w + S\\xi_i`.

    The numpy form is :func:`nnpid_cosim.estimation.updates.sr_update_scalar_structured`:
    :math:`\\hat u = \\sum W_i U_i`, spread :math:`\\sum W_i (U_i-\\hat u)^2`,
    :math:`a = \\sum W_i (U_i - \\hat u)\\xi_i = S^{-1}P_{wu}`, :math:`P_{uu}` = spread + R,
    the guard (``eps`` None: none), :math:`\\hat w^+ = \\hat w + S a\\,\\nu/P_{uu}` and
    :math:`S^+ = S\\,\\mathrm{chol}(I - a a^T/P_{uu})`; a failed downdate (or
    :math:`P_{uu} \\le 0` without the guard) keeps the prior.

    Returns a dict with ``w``, ``S`` (nested lists), ``u_hat``, ``spread``, ``a``, ``pzz``,
    ``fired`` and ``failed`` (0/1).
    """
    n = len(w)
    m = len(u_points)
    stats = scalar_statistics(u_points, weights)
    u_hat, udev, spread = stats["u_hat"], stats["udev"], stats["spread"]
    wu = [float(weights[i]) * udev[i] for i in range(m)]
    a = [_sum([wu[i] * float(xi[i, k]) for i in range(m) if xi[i, k] != 0.0]) for k in range(n)]
    b = _sum([a[k] * a[k] for k in range(n)])
    pzz = spread + r
    if eps is None:
        fired = ca.SX(0.0)
    else:
        pzz, fired = guard_scalar(pzz, b, r, eps)
    pos = pzz > 0.0
    pzz = ca.if_else(pos, pzz, 1.0)
    inv_root = 1.0 / ca.sqrt(pzz)
    low, ok = downdate_factor([a[k] * inv_root for k in range(n)])
    ok = ca.logic_and(ok, pos)
    s_new = matmul(s, low)
    pxz = [_sum([s[i][k] * a[k] for k in range(n) if not _zero(s[i][k])]) for i in range(n)]
    gain = nu / pzz
    w_new = [ca.if_else(ok, w[i] + pxz[i] * gain, w[i]) for i in range(n)]
    s_new = [[ca.if_else(ok, s_new[i][j], s[i][j]) if j <= i else 0.0 for j in range(n)]
             for i in range(n)]  # fmt: skip
    return {
        "w": w_new,
        "S": s_new,
        "u_hat": u_hat,
        "spread": spread,
        "a": a,
        "pzz": pzz,
        "fired": ca.if_else(fired, 1.0, 0.0),
        "failed": ca.if_else(ok, 0.0, 1.0),
    }


def activation(name: str, pre):
    """Hidden activation :math:`\\phi` of the actor (as ``controllers.actor``)."""
    if name == "bipolar":
        return ca.tanh(0.5 * pre)
    if name == "logistic":
        return 0.5 * (1.0 + ca.tanh(0.5 * pre))
    if name == "satlin":
        return clip(pre, -1.0, 1.0)
    raise ValueError(f"unknown activation {name!r}")


def activation_derivative(name: str, pre):
    """:math:`\\phi'` of the activation (1 inside satlin's linear range, 0 outside)."""
    if name == "bipolar":
        t = ca.tanh(0.5 * pre)
        return 0.5 * (1.0 - t * t)
    if name == "logistic":
        t = ca.tanh(0.5 * pre)
        return 0.25 * (1.0 - t * t)
    return ca.if_else(ca.fabs(pre) < 1.0, 1.0, 0.0)
