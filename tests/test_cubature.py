"""Cubature rules: exactness against N(0, I) moments, point counts, signs, refusals."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from nnpid_cosim.estimation import RULES, cubature_rule, n_points, rule_degree

TOL = 1e-10


def gaussian_moment(alpha: tuple[int, ...]) -> float:
    """E[x^alpha] for x ~ N(0, I): prod of (a - 1)!! over the exponents, 0 if any is odd."""
    out = 1.0
    for a in alpha:
        if a % 2:
            return 0.0
        out *= math.prod(range(a - 1, 0, -2))
    return out


def monomials(n: int, degree: int):
    """All exponent tuples of total degree exactly ``degree`` in n variables."""
    for combo in itertools.combinations_with_replacement(range(n), degree):
        alpha = [0] * n
        for i in combo:
            alpha[i] += 1
        yield tuple(alpha)


def rule_errors(points, weights, n: int, degree: int) -> np.ndarray:
    """Relative errors of the rule on every monomial of total degree ``degree``."""
    alphas = np.array(list(monomials(n, degree)), dtype=float)  # (M, n)
    values = weights @ np.prod(points[:, None, :] ** alphas[None], axis=2)
    exact = np.array([gaussian_moment(tuple(int(a) for a in alpha)) for alpha in alphas])
    return np.abs(values - exact) / np.maximum(1.0, np.abs(exact))


CASES = [(name, n) for name in RULES for n in range(2, 9) if n >= RULES[name][1]]


@pytest.mark.parametrize(("name", "n"), CASES)
def test_exact_to_its_degree_and_not_beyond(name, n):
    points, weights = cubature_rule(name, n)
    degree = rule_degree(name)
    assert math.isclose(float(weights.sum()), 1.0, rel_tol=0, abs_tol=1e-13)
    for d in range(degree + 1):
        worst = rule_errors(points, weights, n, d).max()
        assert worst < TOL, f"{name} n={n}: degree {d} monomial error {worst:.3g}"
    # the degrees are odd, so degree + 1 is the next even degree: it must fail
    worst_next = rule_errors(points, weights, n, degree + 1).max()
    assert worst_next > 1e-3, f"{name} n={n} is unexpectedly exact at degree {degree + 1}"
    # the odd degree after it is exact again, by the point set's symmetry
    assert rule_errors(points, weights, n, degree + 2).max() < TOL


@pytest.mark.parametrize(("name", "n"), CASES)
def test_point_counts_and_weight_signs(name, n):
    points, weights = cubature_rule(name, n)
    expected = {"ckf3": 2 * n, "jia5": 2 * n * n + 1, "stroud53": 2**n + 2 * n}[name]
    assert points.shape == (expected, n) and weights.shape == (expected,)
    assert n_points(name, n) == expected
    assert len({tuple(p) for p in np.round(points, 12)}) == expected  # all points distinct
    if name == "jia5" and n > 4:
        assert np.sum(weights < 0) == 2 * n  # the axis points
        assert np.isclose(weights.min(), (4 - n) / (2 * (n + 2) ** 2))
    else:
        assert np.all(weights >= 0)


def test_jia5_matches_the_corrected_equation_19_for_the_actor():
    points, weights = cubature_rule("jia5", 6)
    norms = np.linalg.norm(points, axis=1)
    assert np.isclose(weights[norms == 0].item(), 0.25)
    assert np.allclose(
        weights[np.isclose(norms, math.sqrt(8)) & (np.abs(points).max(1) > 2.5)], -1 / 64
    )
    pair = np.count_nonzero(points, axis=1) == 2
    assert pair.sum() == 60 and np.allclose(weights[pair], 1 / 64)
    assert np.allclose(np.abs(points[pair][points[pair] != 0]), 2.0)  # sqrt((n + 2) / 2)


def test_rules_are_read_only():
    points, weights = cubature_rule("ckf3", 3)
    with pytest.raises(ValueError):
        points[0, 0] = 1.0
    with pytest.raises(ValueError):
        weights[0] = 1.0


@pytest.mark.parametrize(
    ("name", "n", "match"),
    [
        ("ckf5", 6, "accepted rules: 'ckf3', 'jia5', 'stroud53'"),
        ("stroud53", 2, "needs n >= 3"),
        ("stroud53", 21, "<= 20"),
        ("jia5", 1, "needs n >= 2"),
        ("ckf3", 0, "needs n >= 1"),
        ("ckf3", 2.0, "must be an integer"),
        ("ckf3", True, "must be an integer"),
    ],
)
def test_refusals_name_what_is_accepted(name, n, match):
    with pytest.raises(ValueError, match=match):
        cubature_rule(name, n)


def test_rule_degree_refuses_unknown_names():
    with pytest.raises(ValueError, match="accepted rules"):
        rule_degree("gauss")
