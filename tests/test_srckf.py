"""Square-root CKF: agreement with the covariance form, rank-one algebra, the guard, and
positive definiteness over 10,000 random and adversarial updates."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nnpid_cosim.estimation import (
    CovarianceCKF,
    SquareRootCKF,
    chol_downdate,
    chol_update,
    cubature_points,
    cubature_rule,
    sr_measurement_update,
    sr_time_update,
    sr_update_scalar_structured,
    tria,
)

RULES = ("ckf3", "jia5", "stroud53")


def h_two(points):
    """A nonlinear 2-dimensional measurement of a 6-vector."""
    x = points
    return np.stack(
        [
            np.sin(x[..., 0]) + x[..., 1] * x[..., 2],
            np.tanh(x[..., 3] - x[..., 4]) + 0.3 * x[..., 5] ** 3,
        ],
        axis=-1,
    )


def h_one(points):
    """A nonlinear scalar measurement (a small saturating network)."""
    x = points
    return (
        np.tanh(x[..., 0] * x[..., 1])
        + 0.5 * np.sin(x[..., 2])
        + x[..., 3] * np.tanh(x[..., 4] + x[..., 5])
    )


def random_sqrt(rng, batch, n, scale=1.0):
    a = rng.standard_normal((batch, n, n))
    return np.linalg.cholesky(scale * (a @ np.swapaxes(a, -1, -2) / n + 0.2 * np.eye(n)))


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize(
    ("method", "h", "p"), [("tria", h_two, 2), ("tria", h_one, 1), ("rank1", h_one, 1)]
)
def test_square_root_filter_matches_covariance_form(rule, method, h, p):
    rng = np.random.default_rng(11)
    batch, n = 3, 6
    x0 = rng.standard_normal((batch, n))
    sr = SquareRootCKF(rule, x0, batch=batch, P0=0.5, sqrt_q=0.05, method=method)
    cov = CovarianceCKF(rule, x0, batch=batch, P0=0.5, sqrt_q=0.05)
    for _ in range(40):
        sr.predict()
        cov.predict()
        z = rng.standard_normal((batch, p))
        sr.update(h, 0.3, z=z)
        cov.update(h, 0.3, z=z)
        scale = np.abs(cov.P).max()
        assert np.abs(sr.P - cov.P).max() <= 1e-11 * scale
        assert np.abs(sr.x - cov.x).max() <= 1e-11 * max(1.0, np.abs(cov.x).max())
    assert np.all(np.diagonal(sr.S, axis1=1, axis2=2) > 0)
    assert np.array_equal(sr.downdate_failures, cov.downdate_failures)


@pytest.mark.parametrize("rule", RULES)
def test_guard_is_applied_identically_in_both_forms(rule):
    """With h = x1^3, P = I and a tiny R, Jia's weights give c + R < 0 (c = -5 exactly); the
    guarded square-root and covariance forms must still agree and stay positive definite."""
    n = 6
    sr = SquareRootCKF(rule, np.zeros(n), P0=1.0, method="tria")
    cov = CovarianceCKF(rule, np.zeros(n), P0=1.0)
    cube = lambda pts: pts[..., 0] ** 3  # noqa: E731
    r1 = sr.update(cube, 1e-6, innovation=np.ones((1, 1)))
    r2 = cov.update(cube, 1e-6, innovation=np.ones((1, 1)))
    assert bool(r1.guard_fired[0]) == bool(r2.guard_fired[0]) == (rule == "jia5")
    assert np.allclose(sr.P, cov.P, atol=1e-12) and np.allclose(sr.x, cov.x, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(sr.P) > 0)
    if rule == "jia5":
        xi, w = cubature_rule("jia5", n)
        zdev = xi[:, 0] ** 3 - w @ xi[:, 0] ** 3
        c = w @ zdev**2 - (w @ (xi[:, 0] * zdev)) ** 2
        assert np.isclose(c, -5.0)  # the negative Schur complement of docs/algorithms.md 2.3
        assert sr.guard_events[0] == 1


def test_without_guard_an_indefinite_update_keeps_the_prior_and_is_counted():
    n = 6
    sr = SquareRootCKF("jia5", np.zeros(n), P0=1.0, method="rank1", guard_eps=None)
    s_before = sr.S.copy()
    res = sr.update(lambda pts: pts[..., 0] ** 3, 1e-6, innovation=np.ones((1, 1)))
    assert res.failed[0] and sr.downdate_failures[0] == 1
    assert np.array_equal(sr.S, s_before) and np.array_equal(sr.x, np.zeros((1, n)))
    assert np.all(np.isfinite(sr.S))


@pytest.mark.parametrize("rule", RULES)
def test_rank1_tria_and_structured_updates_agree(rule):
    rng = np.random.default_rng(5)
    batch, n = 4, 6
    xi, w = cubature_rule(rule, n)
    for _ in range(20):
        x = rng.standard_normal((batch, n))
        s = random_sqrt(rng, batch, n)
        pts = cubature_points(x, s, xi)
        u = h_one(pts)
        nu = rng.standard_normal(batch)
        r = rng.uniform(1e-3, 1.0, batch)
        a = sr_measurement_update(x, s, pts, u, w, r, innovation=nu[:, None], method="rank1")
        b = sr_measurement_update(x, s, pts, u, w, r, innovation=nu[:, None], method="tria")
        d = sr_update_scalar_structured(x, s, xi, w, u, r, nu)
        for other in (b.s, d[1]):
            assert np.allclose(a.s, other, rtol=0, atol=1e-12)
        for other in (b.x, d[0]):
            assert np.allclose(a.x, other, rtol=0, atol=1e-12)
        assert np.array_equal(a.guard_fired, d[4])


def test_tria_and_rank_one_modifications():
    rng = np.random.default_rng(2)
    a = rng.standard_normal((5, 4, 9))
    s = tria(a)
    assert np.allclose(s, np.tril(s)) and np.all(np.diagonal(s, axis1=1, axis2=2) >= 0)
    assert np.allclose(s @ np.swapaxes(s, 1, 2), a @ np.swapaxes(a, 1, 2))
    v = 0.3 * rng.standard_normal((5, 4))
    up = chol_update(s, v)
    assert np.allclose(
        up @ np.swapaxes(up, 1, 2), s @ np.swapaxes(s, 1, 2) + v[:, :, None] * v[:, None, :]
    )
    down, ok = chol_downdate(up, v)
    assert ok.all() and np.allclose(down, s)
    # a downdate that would make P indefinite fails and keeps the factor
    big = 10.0 * s[:, :, 0]
    kept, ok = chol_downdate(s, big)
    assert not ok.any() and np.array_equal(kept, s)


def test_time_update_adds_q_exactly_and_q0_is_identity():
    rng = np.random.default_rng(3)
    s = random_sqrt(rng, 2, 6)
    assert sr_time_update(s, None) is s and sr_time_update(s, 0.0) is s
    s2 = sr_time_update(s, 0.1)
    assert np.allclose(s2 @ np.swapaxes(s2, 1, 2), s @ np.swapaxes(s, 1, 2) + 0.01 * np.eye(6))
    s3 = sr_time_update(s, np.arange(1.0, 7.0))
    assert np.allclose(
        s3 @ np.swapaxes(s3, 1, 2), s @ np.swapaxes(s, 1, 2) + np.diag(np.arange(1.0, 7.0) ** 2)
    )


def test_refusals():
    with pytest.raises(ValueError, match="exactly one of P0"):
        SquareRootCKF("ckf3", np.zeros(3))
    with pytest.raises(ValueError, match="accepted: 'tria', 'rank1'"):
        SquareRootCKF("ckf3", np.zeros(3), P0=1.0, method="qr")
    with pytest.raises(ValueError, match="accepted rules"):
        SquareRootCKF("ckf5", np.zeros(3), P0=1.0)
    with pytest.raises(ValueError, match="guard_eps"):
        SquareRootCKF("jia5", np.zeros(3), P0=1.0, guard_eps=1.5)
    sr = SquareRootCKF("ckf3", np.zeros((2, 3)), batch=2, P0=1.0, method="rank1")
    with pytest.raises(ValueError, match="exactly one of z"):
        sr.update(lambda p: p[..., 0], 1.0)
    with pytest.raises(ValueError, match="scalar measurement"):
        sr.update(lambda p: p[..., :2], 1.0, z=np.zeros((2, 2)))


# --------------------------------------------------------------------------------------
# 10,000 random updates, including adversarial ones
# --------------------------------------------------------------------------------------

KINDS = ("tanh-net", "cubic", "constant", "clip", "linear")


def measurement(kind: str, coef: np.ndarray):
    def h(pts):
        if kind == "tanh-net":
            return (coef[None, None, 3:] * np.tanh(coef[None, None, :3] * pts[..., :3] * 3)).sum(-1)
        if kind == "cubic":  # strong odd degree-3 terms: Jia's weights give c < 0
            return (coef[None, None, :] * pts**3).sum(-1)
        if kind == "constant":  # P_xz = 0
            return np.zeros(pts.shape[:-1])
        if kind == "clip":  # saturated almost everywhere
            return np.clip(100.0 * (pts @ coef), -1.0, 1.0)
        return pts @ coef

    return h


UPDATES_PER_EXAMPLE = 500  # 20 examples x 25 filters x 20 steps = 10,000 updates


@settings(
    max_examples=20, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(
    seed=st.integers(0, 2**31 - 1),
    rule=st.sampled_from(RULES),
    kind=st.sampled_from(KINDS),
    log_r=st.floats(-14.0, 2.0),
    log_scale=st.floats(-6.0, 3.0),
    log_nu=st.floats(-3.0, 6.0),
    method=st.sampled_from(("rank1", "tria")),
)
def test_covariance_stays_symmetric_positive_definite(
    seed, rule, kind, log_r, log_scale, log_nu, method
):
    rng = np.random.default_rng(seed)
    batch, n, steps = 25, 6, 20
    assert batch * steps == UPDATES_PER_EXAMPLE
    # ill-conditioned priors: spreads over log_scale +- 3 decades
    spreads = 10.0 ** (log_scale + rng.uniform(-3, 3, (batch, n)))
    g = rng.standard_normal((batch, n, 3 * n))
    cov = g @ np.swapaxes(g, 1, 2)
    inv = 1.0 / np.sqrt(np.diagonal(cov, axis1=1, axis2=2))
    corr = 0.9 * cov * inv[:, :, None] * inv[:, None, :] + 0.1 * np.eye(n)
    s0 = np.linalg.cholesky(corr * spreads[:, :, None] * spreads[:, None, :])
    sr = SquareRootCKF(
        rule, rng.standard_normal((batch, n)), batch=batch, S0=s0, sqrt_q=0.0, method=method
    )
    h = measurement(kind, rng.standard_normal(n))
    for _ in range(steps):
        nu = (10.0**log_nu) * rng.standard_normal((batch, 1))
        sr.update(h, 10.0**log_r, innovation=nu)
        s = sr.S
        assert np.all(np.isfinite(s)) and np.all(np.isfinite(sr.x))
        assert np.array_equal(s, np.tril(s))
        diag = np.diagonal(s, axis1=1, axis2=2)
        assert np.all(diag > 0), "square root lost rank: covariance not positive definite"
        p = sr.P
        # positive definite: the Cholesky factorisation of S S^T succeeds (scaled for range)
        d = 1.0 / np.sqrt(np.diagonal(p, axis1=1, axis2=2))
        np.linalg.cholesky(p * d[:, :, None] * d[:, None, :])
    assert sr.n_updates == steps
    assert np.all(sr.guard_events + sr.downdate_failures <= steps)
    if rule != "jia5":
        assert not sr.guard_events.any()  # "auto" guards only signed-weight rules
    elif method == "rank1":
        # the guard keeps ||S^-1 v||^2 <= 1 - eps, so the single downdate cannot fail
        assert not sr.downdate_failures.any()
