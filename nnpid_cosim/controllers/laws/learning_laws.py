"""The three learning controllers as per-joint CasADi laws.

* :func:`nnpid_ac_spec` -- :class:`~nnpid_cosim.controllers.nnpid_ac.NNPIDAC`;
* :func:`ckf_nnpid_spec` -- :class:`~nnpid_cosim.controllers.ckf_nnpid.HybridCKFNNPID`;
* :func:`gradient_nnpid_spec` -- :class:`~nnpid_cosim.controllers.nnpid.GradientNNPID`.

Each follows the numbered steps of its class's docstring; the numeric settings (``q``,
``kappa``, ``r_min``, the fading ``b``, ``gamma``, ``H``, the guard margin, learning rates,
scales, ...) are entries of ``p``, the structural ones (rule, activation, innovation form,
integral form, projection, guard on/off, Jacobian mode, inner iterations) select the
function. ``time_update="tria"`` and ``"cholesky"`` give the same factor (to round-off); the
law always forms it by Cholesky.
"""

from __future__ import annotations

import hashlib

import casadi as ca
import numpy as np

from ..td_critic import CURVATURE_MIN
from .base import JointLawSpec, _Param
from .common import (
    INF,
    actor_command,
    actor_params,
    effective_gains,
    history,
    project_kd,
    regressor_params,
    regressors,
    scales,
    sensitivity,
    sensitivity_params,
)
from .hdp_law import hdp_critic, hdp_params, hold_filter
from .symbolic import activation as phi
from .symbolic import (
    activation_derivative,
    cholesky,
    clip,
    lower_solve_transposed,
    matmul,
    scalar_statistics,
    structured_scalar_update,
)

__all__ = ["nnpid_ac_spec", "ckf_nnpid_spec", "gradient_nnpid_spec"]

N = 6


def _common_params(ctrl) -> list[_Param]:
    return [
        *actor_params(ctrl.actor),
        *regressor_params(ctrl.regressor_settings),
        *sensitivity_params(ctrl.sensitivity_settings),
    ]


def _inputs(state, r, y, p, ctrl, recurrence: bool = False):
    """Regressors, actor inputs x (and the I memory a2), and the sensitivity."""
    w = state["w"]
    u_max = p["u_max"]
    (e, z, d), new = regressors(state, r, y, p, ctrl.regressor_settings, w[1] * w[4], u_max)
    c_p, c_i, c_d = scales(p)
    x = [e / c_p, z / c_i, d / c_d]
    a2 = None
    if recurrence:
        x[1] = (z - state["z"]) / c_i
        a2 = state["a2"]
    g = sensitivity(state, y, p, ctrl.sensitivity_settings, u_max)
    return (e, z, d), x, a2, g, new


def _time_update(s: list[list], q) -> list[list]:
    """:math:`\\mathrm{chol}(S S^T + qI)` for q > 0, else ``S``."""
    st = [[s[j][i] for j in range(N)] for i in range(N)]
    cov = matmul(s, st)
    for i in range(N):
        cov[i][i] = cov[i][i] + q
    low = cholesky(cov)
    return [[ca.if_else(q > 0.0, low[i][j], s[i][j]) if j <= i else ca.SX(0.0)
             for j in range(N)] for i in range(N)]  # fmt: skip


def _points(w: list, s: list[list], xi: np.ndarray) -> list[list]:
    """Cubature points :math:`X_i = w + S\\xi_i`."""
    out = []
    for row in xi:
        point = []
        for i in range(N):
            acc = w[i]
            for k in range(N):
                if row[k] != 0.0 and k <= i:
                    acc = acc + s[i][k] * float(row[k])
            point.append(acc)
        out.append(point)
    return out


def _filter_params(ctrl) -> list[_Param]:
    params = [_Param("q", ctrl.q, "1", 0.0, INF, "random-walk variance of the weights per sample")]
    if ctrl.guard_eps is not None:  # the guard is on (a structural option)
        params.append(_Param("guard_eps", ctrl.guard_eps, "1", 0.0, 1.0, "guard margin epsilon",
                             lower_open=True, upper_open=True))  # fmt: skip
    return params


def _diag(ctrl, w, p, s_update, r_value) -> dict:
    diag = effective_gains(ctrl.actor, w, p)
    if r_value is not None:
        diag["R"] = r_value
    diag["guard_events"] = s_update["guard_events"]
    diag["downdate_failures"] = s_update["downdate_failures"]
    return diag


def nnpid_ac_spec(ctrl) -> JointLawSpec:
    """The law of an :class:`~nnpid_cosim.controllers.nnpid_ac.NNPIDAC` instance."""
    rs = ctrl.regressor_settings
    recurrence = ctrl.integral == "recurrence"
    xi, wts = np.asarray(ctrl.xi), np.asarray(ctrl.rule_weights)
    guarded = ctrl.guard_eps is not None
    b = 1.0 if ctrl.r_fading is None else ctrl.r_fading
    td, hdp = ctrl.critic == "td", ctrl.critic == "hdp"
    params = [
        *_common_params(ctrl),
        *_filter_params(ctrl),
        _Param("r_min", ctrl.r_min, "V^2", 0.0, INF, "floor of R"),
        _Param("r_fading", b, "1", 0.0, 1.0, "fading b of d_k = max(1/k, 1 - b); 1: 1/k"),
    ]
    if td:
        params += [
            _Param("gamma", ctrl.gamma, "1", 0.0, 1.0, "critic discount gamma",
                   upper_open=True),
            _Param("critic_rate", ctrl.critic_rate, "1", 0.0, 2.0,
                   "normalised TD(0) step alpha", lower_open=True, upper_open=True),
            _Param("critic_control_weight", ctrl.critic_control_weight, "1", 0.0, INF,
                   "weight lambda of (u/u_max)^2 in the stage cost"),
            _Param("critic_warmup", ctrl.critic_warmup, "samples", 0.0, INF,
                   "samples the critic learns before it moves the actor"),
        ]  # fmt: skip
    elif hdp:
        params += hdp_params(ctrl)
    else:
        params += [
            _Param("kappa", ctrl.kappa, "V/rad", -INF, INF, "innovation gain kappa"),
            _Param("gamma", ctrl.gamma, "1", 0.0, INF, "critic discount gamma"),
            _Param("horizon", ctrl.horizon, "samples", 0.0, INF,
                   "critic lookahead H (0: no lookahead)"),
        ]  # fmt: skip
    activation = ctrl.actor.activation

    def step(state, r, y, p):
        w = state["w"]
        u_max = p["u_max"]
        (e, _, d), x, a2, g, new = _inputs(state, r, y, p, ctrl, recurrence)
        s = _time_update(state["S"], p["q"])
        u_pts = [
            actor_command(activation, pt, x, u_max, a2, nan_safe=False)[0]
            for pt in _points(w, s, xi)
        ]
        stats = scalar_statistics(u_pts, wts)
        if td:
            nu, value, td_new = _td_critic(state, x, stats, p)
        elif hdp:
            de = _error_change(ctrl, state, e, d, p)
            nu, value, td_new, decide = hdp_critic(state, e, de, x, g, stats, p)
        else:
            nu, value = _model_critic(ctrl, state, e, d, g, stats, p)
        k = state["k"] + 1.0
        d_k = ca.fmax(1.0 / k, 1.0 - p["r_fading"])
        r_prev = state["R"]
        r_new = clip(r_prev + d_k * (nu * nu - r_prev), p["r_min"], INF)
        upd = structured_scalar_update(
            w, s, xi, wts, u_pts, r_new, nu, p["guard_eps"] if guarded else None
        )
        if hdp:  # between decision instants the filter does not step
            upd, r_new, k = hold_filter(decide, state, w, upd, r_new, k)
        w_new = project_kd(upd["w"]) if ctrl.kd_projection else upd["w"]
        u, v, pre = actor_command(activation, w_new, x, u_max, a2)
        new["v_prev"] = v
        history(new, state, u, g)
        new["w"] = w_new
        new["S"] = upd["S"]
        new["R"] = r_new
        new["k"] = k
        new["a2"] = pre[1] if recurrence else state["a2"]
        new["value"] = value
        new["nu"] = nu
        new["guard_events"] = state["guard_events"] + upd["fired"]
        new["downdate_failures"] = state["downdate_failures"] + upd["failed"]
        diag = _diag(ctrl, w_new, p, new, r_new)
        diag["nu"] = nu
        diag["nu_critic"] = nu - _critic_free_innovation(ctrl, e, p)
        if td:
            new["theta"] = td_new["theta"]
            new["td_error"] = td_new["td_error"]
            new["phi"] = td_features(x[0], x[2], u / u_max)
            diag["td_error"] = td_new["td_error"]
        elif hdp:
            new.update(td_new)
            diag["td_error"] = td_new["td_error"]
        return new, u, diag

    options = (ctrl.rule, guarded, ctrl.innovation, ctrl.integral, activation,
               ctrl.kd_projection, rs.anti_windup, rs.derivative,
               ctrl.sensitivity_settings.mode, ctrl.critic)  # fmt: skip
    diagnostics = ["kp", "ki", "kd", "R", "guard_events", "downdate_failures", "nu",
                   "nu_critic"]  # fmt: skip
    return JointLawSpec(
        name=f"nnpid_ac_{ctrl.rule}_" + _tag(options),
        layout=ctrl._layout(),
        shared={"started", "n_samples", "k"},
        params=params,
        diagnostics=diagnostics + (["td_error"] if td or hdp else []),
        step=step,
        cache_key=("nnpid-ac", *options),
    )


def _critic_free_innovation(ctrl, e, p):
    """The innovation without the critic's lookahead, H = 0 (V): the part of nu_k that is
    the actor's own error. The critic's part is nu_k minus this (``docs/algorithms.md`` 4.7).

    ``signed``: :math:`\\kappa s e`; ``value``: :math:`\\kappa (1+\\gamma) e^2/2`;
    ``signed-sqrt``: :math:`\\kappa s e \\sqrt{1+\\gamma}`; the TD and HDP critics: 0 (their
    whole innovation is the critic's).
    """
    if ctrl.critic in ("td", "hdp"):
        return ca.SX(0.0)
    polarity = ca.sign(p["g0"])
    if ctrl.innovation == "signed":
        return p["kappa"] * polarity * e
    if ctrl.innovation == "value":
        return p["kappa"] * (1.0 + p["gamma"]) * 0.5 * e * e
    return p["kappa"] * polarity * e * ca.sqrt(1.0 + p["gamma"])


def _model_critic(ctrl, state, e, d, g, stats, p):
    """Steps 6-7 of NNPIDAC (the one-step successor-error critic): nu_k (V) and V_k."""
    de = _error_change(ctrl, state, e, d, p)
    # the successor errors e_hat_i = e + H (de - g (U_i - u_{k-1})) are affine in U_i:
    # their weighted mean is e_bar = e + H (de - g (u_hat - u_{k-1})) and their weighted
    # mean square e_bar^2 + (H g)^2 sum W_i (U_i - u_hat)^2 (the weights sum to 1)
    horizon = p["horizon"]
    e_bar = e + horizon * (de - g * (stats["u_hat"] - state["u1"]))
    hg = horizon * g
    value = 0.5 * e * e + p["gamma"] * (0.5 * (e_bar * e_bar + hg * hg * stats["spread"]))
    polarity = ca.sign(p["g0"])
    if ctrl.innovation == "signed":
        nu = p["kappa"] * polarity * e_bar
    elif ctrl.innovation == "value":
        nu = p["kappa"] * value
    else:
        nu = p["kappa"] * ca.sign(polarity * e_bar) * ca.sqrt(2.0 * value)
    return nu, value


def _error_change(ctrl, state, e, d, p):
    """The error's change over the last sample (rad): d Ts, or the difference of errors."""
    if ctrl.regressor_settings.derivative == "error":
        return d * p["ts"]
    return ca.if_else(state["started"] > 0.0, e - state["e_prev"], 0.0)


def td_features(e, d, u) -> list:
    """The features phi of :mod:`~nnpid_cosim.controllers.td_critic` of one joint."""
    return [e * e, d * d, u * u, e * d, e * u, d * u, e, d, u, ca.SX(1.0)]


def _td_critic(state, x, stats, p):
    """The TD(0) critic of NNPIDAC (:mod:`~nnpid_cosim.controllers.td_critic`) for one joint.

    The expected successor value :math:`\\sum_i W_i Q(\\bar e, \\bar d, U_i/u_{max})` is
    formed in closed form: Q is quadratic in u, so it is :math:`Q` at the mean command plus
    :math:`\\theta_{u^2}` times the normalised spread (the weights sum to 1).
    """
    u_max = p["u_max"]
    e_n, d_n = x[0], x[2]
    theta = state["theta"]
    nf = len(theta)
    u_bar = stats["u_hat"] / u_max
    phi_mean = td_features(e_n, d_n, u_bar)
    expected = _sum_products(theta, phi_mean) + theta[2] * stats["spread"] / (u_max * u_max)
    u1 = state["u1"] / u_max
    target = 0.5 * (e_n * e_n + p["critic_control_weight"] * u1 * u1) + p["gamma"] * expected
    phi = state["phi"]
    learn = state["n_samples"] >= 1.0
    delta = ca.if_else(learn, target - _sum_products(theta, phi), 0.0)
    norm = 1.0 + _sum_products(phi, phi)
    step = p["critic_rate"] * delta / norm
    theta = [theta[i] + step * phi[i] for i in range(nf)]
    a = theta[2]
    b = theta[4] * e_n + theta[5] * d_n + theta[8]
    valid = a > CURVATURE_MIN
    u_star = clip(-b / (2.0 * ca.if_else(valid, a, 1.0)), -1.0, 1.0)
    active = ca.logic_and(valid, state["n_samples"] >= p["critic_warmup"])
    nu = ca.if_else(active, u_max * u_star - stats["u_hat"], 0.0)
    return nu, target, {"theta": theta, "td_error": delta}


def _sum_products(a: list, b: list):
    acc = a[0] * b[0]
    for ai, bi in zip(a[1:], b[1:], strict=True):
        acc = acc + ai * bi
    return acc


def ckf_nnpid_spec(ctrl) -> JointLawSpec:
    """The law of a :class:`~nnpid_cosim.controllers.ckf_nnpid.HybridCKFNNPID` instance."""
    rs = ctrl.regressor_settings
    xi, wts = np.asarray(ctrl.xi), np.asarray(ctrl.rule_weights)
    guarded = ctrl.guard_eps is not None
    iterations = ctrl.inner_iterations
    params = [
        *_common_params(ctrl),
        *_filter_params(ctrl),
        _Param("r", ctrl.r, "V^2", 0.0, INF, "fixed measurement-noise variance R", lower_open=True),
        _Param("kappa", ctrl.kappa, "V/rad", -INF, INF, "innovation gain kappa"),
        _Param("eta_bp", ctrl.eta_bp, "1/rad", 0.0, INF, "gradient-fusion step (0: off)"),
    ]
    activation = ctrl.actor.activation

    def step(state, r, y, p):
        w = state["w"]
        u_max = p["u_max"]
        (e, _, _), x, _, g, new = _inputs(state, r, y, p, ctrl)
        polarity = ca.sign(p["g0"])
        fusion = p["eta_bp"] > 0.0
        w = [ca.if_else(fusion, w[i] + (p["eta_bp"] * polarity * e) * state["slg"][i], w[i])
             for i in range(N)]  # fmt: skip
        s = _time_update(state["S"], p["q"])
        nu = (p["kappa"] / iterations) * polarity * e
        fired = failed = ca.SX(0.0)
        s_prior, a = s, None
        for _ in range(iterations):
            s_prior = s
            u_pts = [
                actor_command(activation, pt, x, u_max, nan_safe=False)[0]
                for pt in _points(w, s, xi)
            ]
            upd = structured_scalar_update(
                w, s, xi, wts, u_pts, p["r"], nu, p["guard_eps"] if guarded else None
            )
            w, s, a = upd["w"], upd["S"], upd["a"]
            fired, failed = fired + upd["fired"], failed + upd["failed"]
        w = project_kd(w) if ctrl.kd_projection else w
        u, v, _ = actor_command(activation, w, x, u_max)
        new["v_prev"] = v
        history(new, state, u, g)
        new["w"] = w
        new["S"] = s
        slg = lower_solve_transposed(s_prior, a)
        new["slg"] = [ca.if_else(fusion, slg[i], state["slg"][i]) for i in range(N)]
        new["guard_events"] = state["guard_events"] + fired
        new["downdate_failures"] = state["downdate_failures"] + failed
        return new, u, _diag(ctrl, w, p, new, None)

    options = (ctrl.rule, guarded, iterations, activation, ctrl.kd_projection,
               rs.anti_windup, rs.derivative, ctrl.sensitivity_settings.mode)  # fmt: skip
    return JointLawSpec(
        name=f"ckf_nnpid_{ctrl.rule}_" + _tag(options),
        layout=ctrl._layout(),
        shared={"started", "n_samples"},
        params=params,
        diagnostics=["kp", "ki", "kd", "guard_events", "downdate_failures"],
        step=step,
        cache_key=("ckf-nnpid", *options),
    )


def gradient_nnpid_spec(ctrl) -> JointLawSpec:
    """The law of a :class:`~nnpid_cosim.controllers.nnpid.GradientNNPID` instance."""
    rs = ctrl.regressor_settings
    estimated = ctrl.jacobian == "estimated"
    params = [
        *_common_params(ctrl),
        _Param("eta_hidden", ctrl.eta_hidden, "1", 0.0, INF, "learning rate of w1"),
        _Param("eta_out", ctrl.eta_out, "1", 0.0, INF, "learning rate of w2"),
        _Param("jacobian_eps", ctrl.jacobian_eps, "rad or V", 0.0, INF,
               "hold threshold of the estimated Jacobian sign"),
    ]  # fmt: skip
    activation = ctrl.actor.activation

    def step(state, r, y, p):
        w = state["w"]
        u_max = p["u_max"]
        _, x, _, _, new = _inputs(state, r, y, p, ctrl)
        jsign = state["jsign"]
        if estimated:
            dy = y - state["y1"]
            dv = state["v_prev"] - state["v2"]
            eps = p["jacobian_eps"]
            valid = ca.logic_and(
                ca.logic_and(ca.fabs(dy) > eps, ca.fabs(dv) > eps), ca.fabs(state["u1"]) < u_max
            )
            valid = ca.logic_and(valid, state["n_samples"] >= 2.0)
            jsign = ca.if_else(valid, ca.sign(dy * dv), jsign)
        eta = [p["eta_hidden"]] * 3 + [p["eta_out"]] * 3
        step_size = x[0] * jsign
        w_new = [w[i] + eta[i] * step_size * state["grad"][i] for i in range(N)]
        w_new = project_kd(w_new) if ctrl.kd_projection else w_new
        u, v, pre = actor_command(activation, w_new, x, u_max)
        active = ca.if_else(ca.fabs(v) < u_max, 1.0, 0.0)
        scale = active / u_max
        hidden = [phi(activation, pre[j]) for j in range(3)]
        dh = [activation_derivative(activation, pre[j]) for j in range(3)]
        grad = [u_max * w_new[3 + j] * dh[j] * x[j] for j in range(3)]
        grad += [u_max * hidden[j] for j in range(3)]
        new["grad"] = [gi * scale for gi in grad]
        new["v2"] = state["v_prev"]
        new["v_prev"] = v
        history(new, state, u, state["g"])
        new["w"] = w_new
        new["jsign"] = jsign
        return new, u, effective_gains(ctrl.actor, w_new, p)

    options = (ctrl.jacobian, activation, ctrl.kd_projection, rs.anti_windup, rs.derivative)
    return JointLawSpec(
        name="nnpid_" + _tag(options),
        layout=ctrl._layout(),
        shared={"started", "n_samples"},
        params=params,
        diagnostics=["kp", "ki", "kd"],
        step=step,
        cache_key=("nnpid", *options),
    )


def _tag(options: tuple) -> str:
    """A short C-identifier tag of structural options (the full key is in ``cache_key``)."""
    return hashlib.sha1(repr(options).encode()).hexdigest()[:8]
