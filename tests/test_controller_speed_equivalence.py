"""The optimised control laws against reference laws built from the generic functions.

The controllers' ``_compute`` methods fuse numpy calls for speed (see
``benchmarks/bench_controllers.py``). Here the same algorithms are written plainly with the
generic building blocks -- :func:`pid_regressors`, :func:`update_sensitivity`,
:func:`cubature_points`, :meth:`PIDActor.command` and :func:`sr_update_scalar_structured`
-- and both are stepped on the same measurements from the same state: commands and states
must agree to round-off (floating-point reassociation only), for every option that changes
the code path. No timing here.
"""

from __future__ import annotations

import numpy as np
import pytest

from nnpid_cosim.controllers import NNPIDAC, PAPER_LITERAL, GradientNNPID, HybridCKFNNPID
from nnpid_cosim.controllers.regressors import pid_regressors
from nnpid_cosim.controllers.sensitivity import SensitivitySettings, update_sensitivity
from nnpid_cosim.estimation.srckf import cubature_points, sr_update_scalar_structured
from nnpid_cosim.plants import Q0_HANGING, Q_REF

STEPS = 600


def _path(steps: int = STEPS) -> np.ndarray:
    rng = np.random.default_rng(1)
    path = Q0_HANGING + np.linspace(0, 1, steps)[:, None] ** 0.5 * (Q_REF - Q0_HANGING)
    return path + 5e-5 * np.cumsum(rng.standard_normal(path.shape), axis=0)


def _commands(ctrl, w, x, a2):
    """Saturated and raw command and pre-activations (None without the I memory ``a2``)."""
    if a2 is None:
        return (*ctrl.actor.command(w, x), None)
    pre = w[..., :3] * x
    pre[..., 1] += a2
    v = ctrl.u_max * np.sum(w[..., 3:] * ctrl.actor.phi(pre), axis=-1)
    return np.clip(v, -ctrl.u_max, ctrl.u_max), v, pre


def _history(new, state, y, u, g):
    new.update(g=g, y2=state["y1"], y1=new["y_prev"], u2=state["u1"], u1=u)
    new["n_samples"] = state["n_samples"] + 1.0


def _time_update(ctrl, s):
    if ctrl.q > 0.0:
        return np.linalg.cholesky(s @ np.swapaxes(s, -1, -2) + ctrl.q * np.eye(6))
    return s


def _project(ctrl, w):
    if ctrl.kd_projection:
        w = w.copy()
        w[w[:, 2] * w[:, 5] < 0.0, 2] = 0.0
    return w


def reference_nnpid_ac(ctrl: NNPIDAC, state, r, y):
    """algorithms.md 4.3, plainly (time_update "cholesky")."""
    w = state["w"]
    rho, new = pid_regressors(r, y, state, w[:, 1] * w[:, 4], ctrl.regressor_settings)
    x = rho / np.asarray(ctrl.actor.scales)
    a2 = None
    if ctrl.integral == "recurrence":
        x[:, 1] = (rho[:, 1] - state["z"]) / ctrl.actor.scales[1]
        a2 = state["a2"]
    g = update_sensitivity(y, state, ctrl.sensitivity_settings, ctrl.u_max)
    s = _time_update(ctrl, state["S"])
    pts = cubature_points(w, s, ctrl.xi)  # (J, m, 6)
    u_pts = _commands(ctrl, pts, x[:, None, :], None if a2 is None else a2[:, None])[0]
    wts = ctrl.rule_weights
    e = rho[:, 0]
    if ctrl.regressor_settings.derivative == "error":
        de = rho[:, 2] * ctrl.ts
    else:
        de = e - state["e_prev"] if state["started"][0] > 0.0 else 0.0 * e
    e_hat = e[:, None] + ctrl.horizon * (
        de[:, None] - g[:, None] * (u_pts - state["u1"][:, None])
    )  # successor error per point
    e_bar = e_hat @ wts
    value = 0.5 * e**2 + ctrl.gamma * (0.5 * e_hat**2) @ wts
    sign = np.sign(ctrl.sensitivity_settings.g0)
    if ctrl.innovation == "signed":
        nu = ctrl.kappa * sign * e_bar
    elif ctrl.innovation == "value":
        nu = ctrl.kappa * value
    else:
        nu = ctrl.kappa * np.sign(sign * e_bar) * np.sqrt(2.0 * value)
    k = state["k"][0] + 1.0
    d_k = 1.0 / k if ctrl.r_fading is None else max(1.0 / k, 1.0 - ctrl.r_fading)
    r_new = np.maximum(state["R"] + d_k * (nu**2 - state["R"]), ctrl.r_min)
    w_new, s_new, _, _, fired, failed, _ = sr_update_scalar_structured(
        w, s, ctrl.xi, wts, u_pts, r_new, nu, ctrl.guard_eps
    )
    w_new = _project(ctrl, w_new)
    u, v, pre = _commands(ctrl, w_new, x, a2)
    new["v_prev"] = v
    _history(new, state, y, u, g)
    new.update(w=w_new, S=s_new, R=r_new, k=np.array([k]), value=value, nu=nu)
    new["a2"] = pre[:, 1] if a2 is not None else state["a2"]
    new["guard_events"] = state["guard_events"] + fired
    new["downdate_failures"] = state["downdate_failures"] + failed
    return u, new


def reference_ckf_nnpid(ctrl: HybridCKFNNPID, state, r, y):
    """algorithms.md 4.2, plainly (time_update "cholesky")."""
    w = state["w"]
    rho, new = pid_regressors(r, y, state, w[:, 1] * w[:, 4], ctrl.regressor_settings)
    x = rho / np.asarray(ctrl.actor.scales)
    g = update_sensitivity(y, state, ctrl.sensitivity_settings, ctrl.u_max)
    sgn = np.sign(ctrl.sensitivity_settings.g0)
    e = rho[:, 0]
    if ctrl.eta_bp > 0.0:
        w = w + (ctrl.eta_bp * sgn * e)[:, None] * state["slg"]
    s = _time_update(ctrl, state["S"])
    nu = (ctrl.kappa / ctrl.inner_iterations) * sgn * e
    fired_total, failed_total, s_prior, a = 0.0, 0.0, s, None
    for _ in range(ctrl.inner_iterations):
        s_prior = s
        u_pts = ctrl.actor.command(cubature_points(w, s, ctrl.xi), x[:, None, :])[0]
        w, s, _, _, fired, failed, a = sr_update_scalar_structured(
            w, s, ctrl.xi, ctrl.rule_weights, u_pts, np.full(4, ctrl.r), nu, ctrl.guard_eps
        )
        fired_total, failed_total = fired_total + fired, failed_total + failed
    w = _project(ctrl, w)
    u, v = ctrl.actor.command(w, x)
    new["v_prev"] = v
    _history(new, state, y, u, g)
    new.update(w=w, S=s)
    if ctrl.eta_bp > 0.0:
        new["slg"] = np.linalg.solve(np.swapaxes(s_prior, -1, -2), a[..., None])[..., 0]
    else:
        new["slg"] = state["slg"]
    new["guard_events"] = state["guard_events"] + fired_total
    new["downdate_failures"] = state["downdate_failures"] + failed_total
    return u, new


def reference_nnpid(ctrl: GradientNNPID, state, r, y):
    """Cong & Liang's sign-Jacobian gradient step, plainly."""
    w = state["w"]
    rho, new = pid_regressors(r, y, state, w[:, 1] * w[:, 4], ctrl.regressor_settings)
    x = rho / np.asarray(ctrl.actor.scales)
    jsign = state["jsign"]
    if ctrl.jacobian == "estimated" and state["n_samples"][0] >= 2:
        dy, dv = y - state["y1"], state["v_prev"] - state["v2"]
        eps = ctrl.jacobian_eps
        valid = (abs(dy) > eps) & (abs(dv) > eps) & (abs(state["u1"]) < ctrl.u_max)
        jsign = np.where(valid, np.sign(dy * dv), jsign)
    eta = np.array([ctrl.eta_hidden] * 3 + [ctrl.eta_out] * 3)
    w_new = _project(ctrl, w + eta * (x[:, 0] * jsign)[:, None] * state["grad"])
    u, v = ctrl.actor.command(w_new, x)
    active = (np.abs(v) < ctrl.u_max).astype(float)
    new["grad"] = ctrl.actor.gradient(w_new, x) * (active / ctrl.u_max)[:, None]
    new["v2"] = state["v_prev"]
    new["v_prev"] = v
    _history(new, state, y, u, state["g"])
    new.update(w=w_new, jsign=jsign)
    return u, new


CASES = [
    (NNPIDAC, reference_nnpid_ac, {}),
    (NNPIDAC, reference_nnpid_ac, {"kappa": 5.0, "kd_projection": True, "q": 1e-4}),
    (NNPIDAC, reference_nnpid_ac, {"rule": "stroud53", "kd_projection": True, "q": 1e-4}),
    (NNPIDAC, reference_nnpid_ac, {"rule": "ckf3"}),
    (NNPIDAC, reference_nnpid_ac, {**PAPER_LITERAL, "kappa": 1.0}),
    (NNPIDAC, reference_nnpid_ac, {"innovation": "signed-sqrt", "activation": "satlin"}),
    (
        NNPIDAC,
        reference_nnpid_ac,
        {"integral": "recurrence", "derivative": "measurement", "derivative_filter": 0.01},
    ),
    (NNPIDAC, reference_nnpid_ac, {"q": 0.0, "r_fading": None, "r_min": 0.0, "guard_eps": None}),
    (
        NNPIDAC,
        reference_nnpid_ac,
        {"init": "pid", "sensitivity": SensitivitySettings(mode="fixed")},
    ),
    (HybridCKFNNPID, reference_ckf_nnpid, {}),
    (HybridCKFNNPID, reference_ckf_nnpid, {"kappa": 100.0, "kd_projection": True, "r": 100.0}),
    (HybridCKFNNPID, reference_ckf_nnpid, {"rule": "stroud53", "q": 0.0, "activation": "logistic"}),
    (HybridCKFNNPID, reference_ckf_nnpid, {"inner_iterations": 3, "eta_bp": 0.5}),
    (GradientNNPID, reference_nnpid, {}),
    (GradientNNPID, reference_nnpid, {"eta_out": 10.0, "eta_hidden": 0.0}),
    (GradientNNPID, reference_nnpid, {"jacobian": "estimated", "kd_projection": True}),
    (GradientNNPID, reference_nnpid, {"activation": "bipolar", "init": "random"}),
]


@pytest.mark.parametrize(("cls", "reference", "options"), CASES)
def test_optimised_law_equals_the_reference_law(cls, reference, options):
    ctrl = cls(seed=3, **options)
    state = ctrl.initial_state()
    for k, y in enumerate(_path()):
        r = Q_REF if k < STEPS // 2 else Q_REF + 0.3
        u, new = ctrl._compute(state, r, y)
        u_ref, new_ref = reference(ctrl, state, r, y)
        assert set(new) == set(new_ref)
        np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-9, err_msg=f"u at step {k}")
        for key, val in new_ref.items():
            np.testing.assert_allclose(
                new[key], val, rtol=1e-8, atol=1e-10, err_msg=f"{key} at step {k}"
            )
        state = new_ref  # both laws continue from the reference state
