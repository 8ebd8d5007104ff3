"""The CasADi steps of the model-based baselines: computed torque and LQR with integral action.

Both are MIMO laws (:mod:`.arm_base`) on the filtered-difference velocity estimate
:math:`\\hat{\\dot q}` of :func:`~.arm_base.velocity_estimate`, with the measured angles
:math:`y` (rad) standing for :math:`q`; the equations are in the classes' docstrings
(:class:`~nnpid_cosim.controllers.computed_torque.ComputedTorque`,
:class:`~nnpid_cosim.controllers.lqr_i.LQRI`) and ``docs/algorithms.md`` section 7.

Computed torque uses the plant's own CasADi model (:func:`~nnpid_cosim.plants.arm.shared_model`:
the mass matrix, Coriolis and gravity terms, the motor constants): the model it assumes is
an entry of ``p`` (``model_<name>`` for every plant parameter), so the nominal-model
controller and one with another assumed payload are the same compiled function.
"""

from __future__ import annotations

import casadi as ca

from nnpid_cosim.constants import N_JOINTS
from nnpid_cosim.plants.arm import shared_model
from nnpid_cosim.plants.parameters import PARAMETER_NAMES, PARAMETER_TABLE

from .arm_base import ArmLawSpec, velocity_estimate, velocity_params
from .base import _Param
from .symbolic import clip

__all__ = ["computed_torque_spec", "lqr_i_spec", "LQR_GAIN_BLOCKS"]

INF = float("inf")

#: the column blocks of the LQR-I gain matrix K (4 x 12): name, unit, what it multiplies
LQR_GAIN_BLOCKS = (
    ("K_q", "V/rad", "q - r"),
    ("K_qd", "V s/rad", "the velocity estimate"),
    ("K_z", "V/(rad s)", "the integral of q - r"),
)


def _clip(v: ca.SX, u_max) -> ca.SX:
    return ca.vertcat(*[clip(v[j], -u_max, u_max) for j in range(N_JOINTS)])


def _model_params(model_vector) -> list[_Param]:
    out = []
    for spec, value in zip(PARAMETER_TABLE, model_vector, strict=True):
        out.append(_Param(
            f"model_{spec.name}", float(value), spec.unit, spec.lower,
            spec.upper, f"assumed plant parameter: {spec.description}",
            lower_open=spec.lower_open,
        ))  # fmt: skip
    return out


def computed_torque_spec(ctrl) -> ArmLawSpec:
    """The law of a :class:`~nnpid_cosim.controllers.computed_torque.ComputedTorque`."""
    params = [
        *velocity_params(ctrl.ts, ctrl.velocity_filter, ctrl.u_max),
        _Param("omega_n", ctrl.omega_n, "rad/s", 0.0, INF,
               "natural frequency of the designed error dynamics", True, lower_open=True),
        _Param("zeta", ctrl.zeta, "1", 0.0, INF, "damping ratio of the designed error dynamics",
               True, lower_open=True),
        *_model_params(ctrl.model.to_vector()),
    ]  # fmt: skip

    def step(state, r, y, p):
        qd, new = velocity_estimate(state, y, p)
        arm = shared_model()
        pm = ca.vertcat(*[p[f"model_{name}"] for name in PARAMETER_NAMES])
        wn, zeta = p["omega_n"], p["zeta"]
        acc = wn * wn * (r - y) - 2.0 * zeta * wn * qd
        tau = arm.mass_matrix(y, pm) @ acc + arm.coriolis(y, qd, pm) + arm.gravity_torque(y, pm)
        k, resistance, b_m = arm.motor_constants(pm)
        n, eta = p["model_gear_ratio"], p["model_gear_efficiency"]
        drive = p["model_command_limit"] / p["model_supply_voltage"]
        # the velocity over the coming hold: the estimate lags by T_s + T_f (backward
        # difference and zero-order hold T_s/2 each, the filter T_f)
        qd_hold = qd + (p["ts"] + p["velocity_filter"]) * acc
        # (eta * n) is n exactly for eta = 1: the nominal law is unchanged to the bit
        v = drive * (resistance / (eta * n * k) * (tau + n * n * b_m * qd_hold) + k * n * qd_hold)
        return new, _clip(v, p["u_max"]), {"qd_est": qd, "tau": tau}

    return ArmLawSpec(
        name="computed_torque",
        layout=ctrl._layout(),
        params=params,
        diagnostics=["qd_est", "tau"],
        step=step,
        cache_key=("computed-torque",),
    )


def lqr_i_spec(ctrl) -> ArmLawSpec:
    """The law of a :class:`~nnpid_cosim.controllers.lqr_i.LQRI`."""
    gain = ctrl.gain  # (4, 12): command j from [q - r, qd_est, z]
    params = [*velocity_params(ctrl.ts, ctrl.velocity_filter, ctrl.u_max)]
    for b, (name, unit, what) in enumerate(LQR_GAIN_BLOCKS):
        for i in range(N_JOINTS):
            params.append(_Param(
                f"{name}{i + 1}", gain[:, 4 * b + i], unit, -INF, INF,
                f"gain of the command on {what} of joint {i + 1}", True,
            ))  # fmt: skip
    params += [
        _Param("q_op", ctrl.q_op, "rad", -INF, INF, "operating pose of the linearisation", True),
        _Param("u_op", ctrl.u_op, "V", -INF, INF, "holding command at the operating pose", True),
    ]

    def step(state, r, y, p):
        qd, new = velocity_estimate(state, y, p)
        z = state["z_lqr"]
        e = y - r
        gains = [[p[f"{name}{i + 1}"] for i in range(N_JOINTS)] for name, _, _ in LQR_GAIN_BLOCKS]
        v = p["u_op"]
        for block, signal in zip(gains, (e, qd, z), strict=True):
            for i in range(N_JOINTS):
                v = v - block[i] * signal[i]
        u_max = p["u_max"]
        rows = []
        for j in range(N_JOINTS):
            dz = p["ts"] * e[j]
            # conditional integration: freeze z_j while v_j is saturated and the update
            # would push v_j further into the limit (dv_j = -K_z[j, j] dz_j)
            hold = ca.logic_and(ca.fabs(v[j]) > u_max, -gains[2][j][j] * dz * v[j] > 0.0)
            rows.append(ca.if_else(hold, z[j], z[j] + dz))
        new["z_lqr"] = ca.vertcat(*rows)
        return new, _clip(v, u_max), {"qd_est": qd, "z": z}

    return ArmLawSpec(
        name="lqr_i",
        layout=ctrl._layout(),
        params=params,
        diagnostics=["qd_est", "z"],
        step=step,
        cache_key=("lqr-i",),
    )
