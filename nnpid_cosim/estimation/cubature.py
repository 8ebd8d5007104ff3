"""Spherical-radial cubature rules for Gaussian expectations.

Each rule approximates :math:`E_{x\\sim N(0, I_n)}[f(x)] \\approx \\sum_i W_i f(\\xi_i)` with unit
points :math:`\\xi_i` (rows of an ``(m, n)`` array) and weights :math:`W_i` that sum to 1. For
:math:`x\\sim N(m, P)` with :math:`P = S S^T`, evaluate :math:`f` at :math:`m + S\\xi_i`.

Rules (see ``docs/algorithms.md`` section 1 for the derivations and the paper's errata):

``"ckf3"``
    Third-degree spherical-radial rule of Arasaratnam & Haykin (2009): the :math:`2n` points
    :math:`\\pm\\sqrt{n}\\,e_i`, each with weight :math:`1/(2n)`. Exact for every monomial of
    total degree <= 3; any ``n >= 1``.
``"jia5"``
    Fifth-degree rule of Jia, Xin & Cheng (2013), i.e. Stroud's :math:`E_n^{r^2}` 5-2 formula
    with the paper's Eq. 19 corrected: the centre with :math:`W_0 = 2/(n+2)`, the :math:`2n`
    axis points :math:`\\pm\\sqrt{n+2}\\,e_i` with :math:`W_1 = (4-n)/(2(n+2)^2)` (negative for
    ``n > 4``, zero for ``n = 4``) and the :math:`2n(n-1)` pair points
    :math:`\\sqrt{n+2}\\,(\\pm e_k \\pm e_l)/\\sqrt2`, :math:`k < l`, with
    :math:`W_2 = 1/(n+2)^2`: :math:`2n^2 + 1` points, exact to degree 5; any ``n >= 2``.
    For ``n = 4`` the zero-weight axis points are kept, so the count is always
    :math:`2n^2 + 1`.
``"stroud53"``
    Stroud's :math:`E_n^{r^2}` 5-3 formula, all weights positive: the :math:`2n` axis points
    :math:`\\pm\\sqrt{(n+2)/2}\\,e_i` with :math:`W = 4/(n+2)^2` and the :math:`2^n` points
    :math:`\\sqrt{(n+2)/(n-2)}\\,(\\pm1, \\dots, \\pm1)` with
    :math:`W = (n-2)^2 / (2^n (n+2)^2)`: :math:`2^n + 2n` points, exact to degree 5;
    ``3 <= n <= 20`` (the :math:`2^n` growth makes larger ``n`` pointless).
"""

from __future__ import annotations

from itertools import combinations, product

import numpy as np

__all__ = ["RULES", "cubature_rule", "rule_degree", "n_points"]

#: rule name -> (degree of exactness, smallest n, largest n or None, one-line description)
RULES: dict[str, tuple[int, int, int | None, str]] = {
    "ckf3": (3, 1, None, "third-degree spherical-radial rule, 2n points (Arasaratnam & Haykin)"),
    "jia5": (5, 2, None, "fifth-degree rule of Jia, Xin & Cheng, 2n^2+1 points, signed weights"),
    "stroud53": (5, 3, 20, "Stroud E_n^{r^2} 5-3, 2^n+2n points, positive weights"),
}


def _check(name: str, n: int) -> None:
    rule_degree(name)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise ValueError(f"dimension n must be an integer, got {n!r}")
    _, n_min, n_max, _ = RULES[name]
    if n < n_min or (n_max is not None and n > n_max):
        upper = f"<= {n_max}" if n_max is not None else "with no upper limit"
        raise ValueError(
            f"cubature rule {name!r} does not support n = {n}; it needs n >= {n_min} ({upper})"
        )


def rule_degree(name: str) -> int:
    """Degree of polynomial exactness of the rule ``name`` ("ckf3": 3, "jia5"/"stroud53": 5)."""
    if name not in RULES:
        accepted = ", ".join(f"{k!r}" for k in RULES)
        raise ValueError(f"unknown cubature rule {name!r}; accepted rules: {accepted}")
    return RULES[name][0]


def n_points(name: str, n: int) -> int:
    """Number of points of the rule ``name`` in dimension ``n``."""
    _check(name, n)
    if name == "ckf3":
        return 2 * n
    if name == "jia5":
        return 2 * n * n + 1
    return 2**n + 2 * n


def _ckf3(n: int) -> tuple[np.ndarray, np.ndarray]:
    eye = np.eye(n)
    points = np.sqrt(n) * np.vstack([eye, -eye])
    weights = np.full(2 * n, 1.0 / (2 * n))
    return points, weights


def _jia5(n: int) -> tuple[np.ndarray, np.ndarray]:
    lam = np.sqrt(n + 2.0)
    eye = np.eye(n)
    pairs = []
    for k, j in combinations(range(n), 2):
        for sk, sl in product((1.0, -1.0), repeat=2):
            p = np.zeros(n)
            p[k], p[j] = sk, sl
            pairs.append(p)
    pair_pts = lam * np.asarray(pairs).reshape(-1, n) / np.sqrt(2.0)
    points = np.vstack([np.zeros((1, n)), lam * eye, -lam * eye, pair_pts])
    w0 = 2.0 / (n + 2.0)
    w1 = (4.0 - n) / (2.0 * (n + 2.0) ** 2)
    w2 = 1.0 / (n + 2.0) ** 2
    weights = np.concatenate([[w0], np.full(2 * n, w1), np.full(len(pair_pts), w2)])
    return points, weights


def _stroud53(n: int) -> tuple[np.ndarray, np.ndarray]:
    eye = np.eye(n)
    lam = np.sqrt((n + 2.0) / 2.0)
    mu = np.sqrt((n + 2.0) / (n - 2.0))
    corners = mu * np.asarray(list(product((1.0, -1.0), repeat=n)))
    points = np.vstack([lam * eye, -lam * eye, corners])
    wa = 4.0 / (n + 2.0) ** 2
    wb = (n - 2.0) ** 2 / (2.0**n * (n + 2.0) ** 2)
    weights = np.concatenate([np.full(2 * n, wa), np.full(2**n, wb)])
    return points, weights


def cubature_rule(name: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit points and weights of a cubature rule for :math:`N(0, I_n)`.

    Parameters
    ----------
    name : {"ckf3", "jia5", "stroud53"}
        The rule; see the module docstring.
    n : int
        Dimension of the Gaussian (``n >= 1`` for ckf3, ``>= 2`` for jia5,
        ``3 <= n <= 20`` for stroud53).

    Returns
    -------
    points : numpy.ndarray, shape (m, n)
        Unit cubature points :math:`\\xi_i` (dimensionless, in units of standard deviations).
    weights : numpy.ndarray, shape (m,)
        Weights :math:`W_i`, summing to 1 (some negative for ``"jia5"`` with ``n > 4``).

    Raises
    ------
    ValueError
        If ``name`` is not a known rule or ``n`` is outside the rule's range.

    Examples
    --------
    >>> xi, w = cubature_rule("jia5", 6)
    >>> xi.shape, round(float(w.sum()), 12), round(float(w.min()), 6)
    ((73, 6), 1.0, -0.015625)
    """
    _check(name, n)
    n = int(n)
    builder = {"ckf3": _ckf3, "jia5": _jia5, "stroud53": _stroud53}[name]
    points, weights = builder(n)
    points.setflags(write=False)
    weights.setflags(write=False)
    return points, weights
