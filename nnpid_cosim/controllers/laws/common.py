"""Per-joint CasADi pieces shared by the laws: regressors, plant sensitivity, the actor.

Each function is one step of the equations in the controller modules' docstrings (named in
its docstring), on SX scalars of one joint; the tests check each against a numpy oracle of
its own (``tests/reference/``).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from nnpid_cosim.constants import N_JOINTS

from ..actor import PIDActor
from ..regressors import RegressorSettings
from ..sensitivity import SensitivitySettings
from .base import _Param
from .symbolic import activation, clip

__all__ = [
    "STATE_INFO",
    "regressor_params",
    "regressors",
    "sensitivity_params",
    "sensitivity",
    "actor_params",
    "actor_command",
    "effective_gains",
    "history",
]

INF = float("inf")

#: state key -> (unit, description), for :class:`~.base.LawState`
STATE_INFO: dict[str, tuple[str, str]] = {
    "e_prev": ("rad", "previous error e_{k-1}"),
    "y_prev": ("rad", "previous measurement y_{k-1}"),
    "z": ("rad s", "integral regressor z_k (anti-windup, clipped)"),
    "d": ("rad/s", "derivative regressor d_k"),
    "v_prev": ("V", "previous unsaturated command v_{k-1}"),
    "started": ("1", "1 after the first sample (bumpless start), shared by the joints"),
    "g": ("rad/V", "plant-sensitivity estimate g_k"),
    "y1": ("rad", "y_{k-1} of the sensitivity estimator"),
    "y2": ("rad", "y_{k-2} of the sensitivity estimator"),
    "u1": ("V", "previous saturated command u_{k-1}"),
    "u2": ("V", "command u_{k-2}"),
    "n_samples": ("1", "number of samples taken, shared by the joints"),
    "w": ("1", "actor weights [w1_P, w1_I, w1_D, w2_P, w2_I, w2_D] per joint"),
    "S": ("1", "lower Cholesky factor of the weight covariance per joint (row-major 6x6)"),
    "guard_events": ("1", "number of guard firings per joint"),
    "downdate_failures": ("1", "number of failed downdates (prior kept) per joint"),
    "R": ("V^2", "adaptive measurement-noise variance R_k"),
    "k": ("1", "sample counter of the R adaptation, shared by the joints"),
    "a2": ("1", "I pre-activation memory (integral='recurrence')"),
    "value": (
        "rad^2",
        "critic value V_k (critic='td': the TD target, critic='hdp': "
        "sum_i W_i J_i, both in units of c_P^2)",
    ),
    "nu": ("V", "signed innovation nu_k"),
    "slg": ("1/V", "statistical-linearisation gradient P^-1 P_wu (gradient fusion)"),
    "grad": ("1/V", "network gradient dv/dw / u_max at the previous sample"),
    "jsign": ("1", "plant-Jacobian sign estimate"),
    "v2": ("V", "unsaturated command v_{k-2}"),
    "theta": (
        "1",
        "parameters of the quadratic TD(0) critic Q(e, d, u) (critic='hdp': of "
        "the state value V(e, d)) per joint",
    ),
    "psi": ("1", "HDP critic features of the previous decision instant's (e, d) per joint"),
    "phi": ("1", "critic features of the previous sample's (e, d, u) per joint"),
    "td_error": ("1", "TD (or HDP) error delta_k of the critic per joint"),
    "qd_est": ("rad/s", "filtered-difference joint velocity estimate (MIMO baselines)"),
    "z_lqr": ("rad s", "integral of q - r of LQR-I (conditional integration)"),
    "u_held": ("V", "NMPC command held since the last decision"),
    "count": ("1", "NMPC sample counter (a decision when a multiple of the samples per decision)"),
    "failures": ("1", "NMPC decisions with an iteration whose QP failed"),
    "d_est": ("V", "NMPC input-disturbance estimate"),
    "x_pred": ("rad, rad/s", "NMPC prediction of the next decision's state (q, qd)"),
    "b_pred": ("rad/V, rad/(s V)", "NMPC dF/du at the last decision (8x4, column-major)"),
    "plan": ("V", "NMPC warm start: the last plan's moves shifted by one decision period"),
}


def regressor_params(rs: RegressorSettings) -> list[_Param]:
    """Numeric settings of the regressors: ts, z_max, derivative_filter."""
    return [
        _Param("ts", rs.ts, "s", 0.0, INF, "control period Ts", lower_open=True),
        _Param("z_max", rs.z_max, "rad s", 0.0, INF, "clip of the integral regressor",
               lower_open=True),
        _Param("derivative_filter", rs.derivative_filter, "s", 0.0, INF,
               "derivative filter time constant T_f (0: none)"),
    ]  # fmt: skip


def regressors(state: dict, r, y, p: dict, rs: RegressorSettings, ki_sign, u_max) -> tuple:
    """The PID regressors of :mod:`~nnpid_cosim.controllers.regressors` for one joint.

    Returns ``(e, z_new, d_new)`` and the new memories (``v_prev`` passed through).
    """
    e = r - y
    z_prev = state["z"]
    z_new = clip(z_prev + p["ts"] * e, -p["z_max"], p["z_max"])
    if rs.anti_windup:
        v_prev = state["v_prev"]
        hold = ca.logic_and(ca.fabs(v_prev) > u_max, ki_sign * e * v_prev > 0.0)
        z_new = ca.if_else(hold, z_prev, z_new)
    raw = (e - state["e_prev"]) if rs.derivative == "error" else (state["y_prev"] - y)
    tf = p["derivative_filter"]
    filtered = (tf * state["d"] + raw) * (1.0 / (tf + p["ts"]))
    d_new = ca.if_else(tf == 0.0, raw * (1.0 / p["ts"]), filtered)
    d_new = ca.if_else(state["started"] > 0.0, d_new, 0.0)
    new = {
        "e_prev": e,
        "y_prev": y,
        "z": z_new,
        "d": d_new,
        "v_prev": state["v_prev"],
        "started": ca.SX(1.0),
    }
    return (e, z_new, d_new), new


def sensitivity_params(ss: SensitivitySettings) -> list[_Param]:
    """Numeric settings of the sensitivity estimator: g0, mu, lam, g_min."""
    return [
        _Param(
            "g0",
            ss.g0,
            "rad/V",
            -INF,
            INF,
            "initial/reset sensitivity (sign: the actuator polarity; nonzero)",
        ),
        _Param(
            "mu",
            ss.mu,
            "1",
            0.0,
            2.0,
            "projection step of the sensitivity estimator",
            lower_open=True,
            upper_open=True,
        ),
        _Param(
            "lam",
            ss.lam,
            "V^2",
            0.0,
            INF,
            "regularisation of the sensitivity estimator",
            lower_open=True,
        ),
        _Param("g_min", ss.g_min, "rad/V", 0.0, INF, "reset threshold of the sensitivity"),
    ]


def sensitivity(state: dict, y, p: dict, ss: SensitivitySettings, u_max):
    """The sensitivity update of :mod:`~nnpid_cosim.controllers.sensitivity` for one joint."""
    g = state["g"]
    if ss.mode == "fixed":
        return g
    u1, u2 = state["u1"], state["u2"]
    du = u1 - u2
    d2y = y - 2.0 * state["y1"] + state["y2"]
    g_new = g + (p["mu"] * du) * (d2y - g * du) / (p["lam"] + du * du)
    held = ca.logic_or(ca.fabs(u1) >= u_max, ca.fabs(u2) >= u_max)
    g_new = ca.if_else(held, g, g_new)
    signed = g_new * ca.sign(p["g0"])
    bad = ca.logic_or(signed < p["g_min"], signed <= 0.0)
    g_new = ca.if_else(bad, p["g0"], g_new)
    return ca.if_else(state["n_samples"] < 2.0, g, g_new)


def actor_params(actor: PIDActor) -> list[_Param]:
    """Numeric settings of the actor: u_max and the regressor scales c_P, c_I, c_D."""
    c_p, c_i, c_d = actor.scales
    return [
        _Param(
            "u_max",
            actor.u_max,
            "V",
            0.0,
            INF,
            "command saturation and output scale",
            lower_open=True,
        ),
        _Param("c_P", c_p, "rad", 0.0, INF, "regressor scale of the P input", lower_open=True),
        _Param("c_I", c_i, "rad s", 0.0, INF, "regressor scale of the I input", lower_open=True),
        _Param("c_D", c_d, "rad/s", 0.0, INF, "regressor scale of the D input", lower_open=True),
    ]


def scales(p: dict) -> tuple:
    """(c_P, c_I, c_D) from the parameters."""
    return p["c_P"], p["c_I"], p["c_D"]


def actor_command(name: str, w: list, x: list, u_max, a2=None, nan_safe: bool = True):
    """The actor's command (:mod:`~nnpid_cosim.controllers.actor`) for one joint.

    Returns the saturated command, the raw command and the pre-activations; ``a2`` is added
    to the I pre-activation (``integral="recurrence"``). ``nan_safe=False`` saturates with
    plain ``fmin``/``fmax`` (cheaper; for the cubature points, whose NaN reaches the command
    through the innovation anyway).
    """
    pre = [w[j] * x[j] for j in range(3)]
    if a2 is not None:
        pre[1] = pre[1] + a2
    hidden = [activation(name, v) for v in pre]
    total = w[3] * hidden[0]
    total = total + w[4] * hidden[1]
    total = total + w[5] * hidden[2]
    v = u_max * total
    u = clip(v, -u_max, u_max) if nan_safe else ca.fmin(ca.fmax(v, -u_max), u_max)
    return u, v, pre


def effective_gains(actor: PIDActor, w: list, p: dict) -> dict:
    """Small-signal Kp, Ki, Kd (V/rad, V/(rad s), V s/rad) of weights ``w``."""
    slope = actor.slope0
    return {
        key: p["u_max"] * w[3 + j] * w[j] * slope / c
        for j, (key, c) in enumerate(zip(("kp", "ki", "kd"), scales(p), strict=True))
    }


def history(new: dict, state: dict, u, g) -> None:
    """Shift the sensitivity estimator's histories (as ``LearningController``)."""
    new["g"] = g
    new["y2"] = state["y1"]
    new["y1"] = new["y_prev"]
    new["u2"] = state["u1"]
    new["u1"] = u
    new["n_samples"] = state["n_samples"] + 1.0


def project_kd(w: list) -> list:
    """Kd >= 0 projection: :math:`w^1_3 \\leftarrow 0` where :math:`w^1_3 w^2_3 < 0`."""
    w = list(w)
    w[2] = ca.if_else(w[2] * w[5] < 0.0, 0.0, w[2])
    return w


def per_joint(value) -> np.ndarray:
    """A setting as a (4,) array."""
    return np.broadcast_to(np.asarray(value, dtype=float), (N_JOINTS,)).copy()
