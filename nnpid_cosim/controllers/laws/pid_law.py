"""The discrete PID (:class:`~nnpid_cosim.controllers.pid.PID`) as a per-joint CasADi law.

:math:`v_k = K_p e_k + K_i z_k + K_d d_k`, :math:`u_k = \\mathrm{sat}_{\\pm u_{max}}(v_k)`
with the regressors of :mod:`~nnpid_cosim.controllers.regressors` (anti-windup with the sign
of :math:`K_i`). Gains, ``u_max``, ``ts``, ``z_max`` and the derivative filter are entries of
``p``; ``anti_windup`` and ``derivative`` select the function.
"""

from __future__ import annotations

import casadi as ca

from .base import JointLawSpec, _Param
from .common import INF, regressor_params, regressors
from .symbolic import clip

__all__ = ["pid_spec"]


def pid_spec(ctrl) -> JointLawSpec:
    """The law of a :class:`~nnpid_cosim.controllers.pid.PID` instance."""
    rs = ctrl.regressor_settings
    params = [
        _Param("kp", ctrl.gains[:, 0], "V/rad", -INF, INF, "proportional gain Kp", True),
        _Param("ki", ctrl.gains[:, 1], "V/(rad s)", -INF, INF, "integral gain Ki", True),
        _Param("kd", ctrl.gains[:, 2], "V s/rad", -INF, INF, "derivative gain Kd", True),
        _Param("u_max", ctrl.u_max, "V", 0.0, INF, "command saturation", lower_open=True),
        *regressor_params(rs),
    ]

    def step(state, r, y, p):
        (e, z, d), new = regressors(state, r, y, p, rs, ca.sign(p["ki"]), p["u_max"])
        v = p["kp"] * e
        v = v + p["ki"] * z
        v = v + p["kd"] * d
        new["v_prev"] = v
        u = clip(v, -p["u_max"], p["u_max"])
        return new, u, {"kp": p["kp"], "ki": p["ki"], "kd": p["kd"]}

    key = ("pid", rs.anti_windup, rs.derivative)
    return JointLawSpec(
        name=f"pid_{'aw' if rs.anti_windup else 'free'}_{rs.derivative}",
        layout=ctrl._layout(),
        shared={"started"},
        params=params,
        diagnostics=["kp", "ki", "kd"],
        step=step,
        cache_key=key,
    )
