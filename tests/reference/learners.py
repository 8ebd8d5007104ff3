"""The learning controllers' sample steps in numpy: the oracles of gradient NNPID and
CKF-NNPID, and the steps every learner shares (regressors, sensitivity, history,
projection, time update).

The maths is in :mod:`nnpid_cosim.controllers.learning`, :mod:`~nnpid_cosim.controllers.nnpid`
and :mod:`~nnpid_cosim.controllers.ckf_nnpid`. The square-root cubature algebra is the
package's numpy filter (:mod:`nnpid_cosim.estimation`), which has tests of its own.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from nnpid_cosim.constants import N_JOINTS
from nnpid_cosim.controllers.actor import N_WEIGHTS
from nnpid_cosim.estimation.algebra import cubature_points, tria
from nnpid_cosim.estimation.updates import sr_update_scalar_structured

from .actor import evaluate, gradient
from .regressors import pid_regressors
from .sensitivity import update_sensitivity

__all__ = [
    "inputs",
    "store_history",
    "project",
    "time_update",
    "diagnostic_arrays",
    "filtered_diagnostic_arrays",
    "gradient_nnpid_step",
    "ckf_nnpid_step",
]


def inputs(ctrl, state: Mapping[str, np.ndarray], r: np.ndarray, y: np.ndarray,
           recurrence: bool = False):  # fmt: skip
    """Regressors, actor inputs, I memory and plant sensitivity of one sample.

    Returns ``rho`` (J, 3) = [e, z, d] (anti-windup with the sign of the I gain
    :math:`w^1_2 w^2_2`), the actor inputs ``x = rho / c`` (J, 3) -- with ``recurrence`` the
    I input is the increment :math:`(z_k - z_{k-1})/c_I` and ``a2`` the I memory, else
    ``a2`` is None --, the sensitivity estimate ``g`` and the new regressor memories.
    """
    w = state["w"]
    rho, new = pid_regressors(r, y, state, w[:, 1] * w[:, 4], ctrl.regressor_settings)
    x = rho / np.asarray(ctrl.actor.scales)
    a2 = None
    if recurrence:
        x[:, 1] = (rho[:, 1] - state["z"]) / ctrl.actor.scales[1]
        a2 = state["a2"]
    g = update_sensitivity(y, state, ctrl.sensitivity_settings, ctrl.u_max)
    return rho, x, a2, g, new


def store_history(new: dict, state: Mapping, y: np.ndarray, u: np.ndarray, g) -> None:
    """Shift the sensitivity estimator's histories (keys g, y1, y2, u1, u2, n_samples)."""
    new["g"] = g
    new["y2"] = state["y1"]
    new["y1"] = new["y_prev"]
    new["u2"] = state["u1"]
    new["u1"] = u
    new["n_samples"] = state["n_samples"] + 1.0


def project(ctrl, w: np.ndarray) -> np.ndarray:
    """The Kd >= 0 projection if enabled: :math:`w^1_3 = 0` where :math:`w^1_3 w^2_3 < 0`."""
    if ctrl.kd_projection:
        w = w.copy()
        w[w[:, 2] * w[:, 5] < 0.0, 2] = 0.0
    return w


def time_update(ctrl, s: np.ndarray) -> np.ndarray:
    """:math:`\\mathrm{chol}(S S^T + qI)` (q > 0), or ``S`` (q = 0); ``"tria"``: QR."""
    if ctrl.q == 0.0:
        return s
    if ctrl.time_update == "tria":
        sq = np.broadcast_to(np.sqrt(ctrl.q) * np.eye(N_WEIGHTS), s.shape)
        return tria(np.concatenate([s, sq], axis=-1))
    return np.linalg.cholesky(s @ np.swapaxes(s, -1, -2) + ctrl.q * np.eye(N_WEIGHTS))


def diagnostic_arrays(ctrl, state: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The effective gains Kp, Ki, Kd of the weights (V/rad, V/(rad s), V s/rad)."""
    gains = ctrl.actor.effective_gains(state["w"])
    return {"kp": gains[:, 0], "ki": gains[:, 1], "kd": gains[:, 2]}


def filtered_diagnostic_arrays(ctrl, state: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """:func:`diagnostic_arrays` and the filter's guard and downdate counters."""
    out = diagnostic_arrays(ctrl, state)
    out["guard_events"] = state["guard_events"]
    out["downdate_failures"] = state["downdate_failures"]
    return out


def gradient_nnpid_step(
    ctrl, state: Mapping[str, np.ndarray], r: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The gradient NNPID's command (V) and new state: the sign-Jacobian gradient step on the
    previous sample's network gradient, then the command of the new weights."""
    w = state["w"]
    _, x, _, _, new = inputs(ctrl, state, r, y)
    jsign = state["jsign"]
    if ctrl.jacobian == "estimated" and state["n_samples"][0] >= 2:
        dy, dv = y - state["y1"], state["v_prev"] - state["v2"]
        eps = ctrl.jacobian_eps
        valid = (abs(dy) > eps) & (abs(dv) > eps) & (abs(state["u1"]) < ctrl.u_max)
        jsign = np.where(valid, np.sign(dy * dv), jsign)
    eta = np.array([ctrl.eta_hidden] * 3 + [ctrl.eta_out] * 3)
    w_new = project(ctrl, w + eta * (x[:, 0] * jsign)[:, None] * state["grad"])
    u, v, _ = evaluate(ctrl.actor, w_new, x, None)
    active = (np.abs(v) < ctrl.u_max).astype(float)
    new["grad"] = gradient(ctrl.actor, w_new, x) * (active / ctrl.u_max)[:, None]
    new["v2"] = state["v_prev"]
    new["v_prev"] = v
    store_history(new, state, y, u, state["g"])
    new.update(w=w_new, jsign=jsign)
    return u, new


def ckf_nnpid_step(
    ctrl, state: Mapping[str, np.ndarray], r: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """CKF-NNPID's command (V) and new state: optional gradient fusion, the time update, then
    ``inner_iterations`` SRCKF measurement updates with the innovation kappa s e / M."""
    w = state["w"]
    rho, x, _, g, new = inputs(ctrl, state, r, y)
    sgn = np.sign(ctrl.sensitivity_settings.g0)  # the estimator keeps the polarity
    e = rho[:, 0]
    if ctrl.eta_bp > 0.0:  # gradient fusion
        w = w + (ctrl.eta_bp * sgn * e)[:, None] * state["slg"]
    s = time_update(ctrl, state["S"])
    nu = (ctrl.kappa / ctrl.inner_iterations) * sgn * e
    r_vec = np.full(N_JOINTS, ctrl.r)
    fired_total, failed_total, s_prior, a = 0.0, 0.0, s, None
    for _ in range(ctrl.inner_iterations):
        s_prior = s
        u_pts = evaluate(ctrl.actor, cubature_points(w, s, ctrl.xi), x[:, None, :], None)[0]
        w, s, _, _, fired, failed, a = sr_update_scalar_structured(
            w, s, ctrl.xi, ctrl.rule_weights, u_pts, r_vec, nu, ctrl.guard_eps
        )
        fired_total, failed_total = fired_total + fired, failed_total + failed
    w = project(ctrl, w)
    u, v, _ = evaluate(ctrl.actor, w, x, None)
    new["v_prev"] = v
    store_history(new, state, y, u, g)
    new.update(w=w, S=s)
    if ctrl.eta_bp > 0.0:  # P^{-1} P_wu = S^{-T} a
        new["slg"] = np.linalg.solve(np.swapaxes(s_prior, -1, -2), a[..., None])[..., 0]
    else:
        new["slg"] = state["slg"]
    new["guard_events"] = state["guard_events"] + fired_total
    new["downdate_failures"] = state["downdate_failures"] + failed_total
    return u, new
