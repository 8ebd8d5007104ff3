"""The NMPC's sample step written again, in numpy: the oracle of its CasADi law.

The package's NMPC is one CasADi function (``nnpid_cosim.controllers.laws.nmpc_law``: the
prediction step chained from one substep's function, the SQP unrolled, the QP solved by
``qrqp`` inside generated C, the disturbance update by the normal equations). This oracle
takes the other road wherever there is one: the prediction step over a decision period is
one composed CasADi expression differentiated as a whole (the plant's CasADi model supplies
M, c, G; it is evaluated numerically in CasADi's virtual machine), the sensitivities are
propagated over the unblocked horizon and summed by the blocking matrix afterwards, the
disturbance update is ``numpy.linalg.lstsq``, the SQP is a Python loop that stops where the
package's unrolled iterations are skipped, and each QP is a fresh ``qrqp`` solver called
from Python. What it shares with the law is the model and the QP solver's algorithm.

:class:`ReferenceNMPC` has the block's ``step_control(r, y) -> u`` and ``state``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from nnpid_cosim.plants.arm import shared_model

__all__ = ["ReferenceNMPC"]

N_JOINTS = 4
N_X = 2 * N_JOINTS


class ReferenceNMPC:
    """The oracle of ``NMPC(**settings)`` (the same settings, read from the block)."""

    def __init__(self, block) -> None:
        self.b = block
        self.step_fn, self.hold_fn = self._functions()
        n_u = N_JOINTS * len(block.blocks)
        self.qp = ca.conic("oracle_qp", "qrqp", {"h": ca.Sparsity.dense(n_u, n_u),
                           "a": ca.Sparsity(0, n_u)},
                           {"print_iter": False, "print_header": False,
                            "error_on_fail": False})  # fmt: skip
        starts = np.cumsum([0, *block.blocks[:-1]])
        owner = np.searchsorted(starts, np.arange(block.horizon), side="right") - 1
        self.expand = np.kron(np.eye(len(block.blocks))[owner], np.eye(N_JOINTS))
        self.starts = starts
        self.state = {"y_prev": np.zeros(4), "qd_est": np.zeros(4), "count": 0,
                      "failures": 0, "d_est": np.zeros(4), "x_pred": np.zeros(N_X),
                      "b_pred": np.zeros((N_X, 4)), "u_held": np.zeros(4)}  # fmt: skip
        self.warm = None

    def _functions(self):
        b, arm = self.b, shared_model()
        p = b.model.to_vector()
        x, u = ca.SX.sym("x", N_X), ca.SX.sym("u", N_JOINTS)
        k, resistance, b_m = arm.motor_constants(p)
        n, eta = b.model.gear_ratio, b.model.gear_efficiency
        damping = eta * (k * n) ** 2 / resistance + n * n * b_m
        drive = b.model.supply_voltage / b.model.command_limit
        h = b.decision_period / b.substeps
        q, qd = x[:N_JOINTS], x[N_JOINTS:]
        for _ in range(b.substeps):
            mass = arm.mass_matrix(q, p)
            force = (eta * n * k / resistance * drive * u - arm.coriolis(q, qd, p)
                     - arm.gravity_torque(q, p))  # fmt: skip
            qd = ca.solve(mass + h * damping * ca.SX.eye(N_JOINTS), mass @ qd + h * force)
            q = q + h * qd
        x_next = ca.vertcat(q, qd)
        step = ca.Function("oracle_step", [x, u], [x_next, ca.jacobian(x_next, x),
                                                    ca.jacobian(x_next, u)])  # fmt: skip
        r = ca.SX.sym("r", N_JOINTS)
        hold = ca.Function(
            "oracle_hold", [r], [arm.gravity_torque(r, p) * resistance / (eta * n * k * drive)]
        )
        return step, hold

    def _predict(self, x, u):
        x_next, a, b = self.step_fn(x, u)
        return np.array(x_next).ravel(), np.array(a), np.array(b)

    def _residuals(self, x0, r, u_seq, u_hold, d):
        b, n = self.b, self.b.horizon
        n_u = N_JOINTS * n
        scale = np.concatenate([np.full(4, 1 / b.angle_tolerance),
                                np.full(4, 1 / b.velocity_tolerance)])  # fmt: skip
        res, jac = [], []
        sens, x = np.zeros((N_X, n_u)), x0
        for i in range(n):
            x, a, bm = self._predict(x, u_seq[i] + d)
            sens = a @ sens
            sens[:, 4 * i : 4 * (i + 1)] += bm
            res.append((x - np.concatenate([r, np.zeros(4)])) * scale)
            jac.append(sens * scale[:, None])
        res.append((u_seq - u_hold).reshape(-1) / b.u_max)
        jac.append(np.eye(n_u) / b.u_max)
        return np.concatenate(res), np.vstack(jac)

    def _solve(self, x0, r, d):
        b = self.b
        u_hold = np.clip(np.array(self.hold_fn(r)).ravel() - d, -b.u_max, b.u_max)
        if self.warm is None:
            moves = np.tile(u_hold, len(b.blocks))
        else:
            shifted = np.vstack([self.warm[1:], self.warm[-1:]])
            moves = shifted[self.starts].reshape(-1)
        failed = False
        for _ in range(b.max_iterations):
            u_seq = (self.expand @ moves).reshape(b.horizon, 4)
            res, jac = self._residuals(x0, r, u_seq, u_hold, d)
            jac = jac @ self.expand
            hess, grad = jac.T @ jac, jac.T @ res
            lower, upper = -b.u_max - moves, b.u_max - moves
            sol = self.qp(h=hess, g=grad, lbx=lower, ubx=upper, x0=np.zeros(moves.size))
            delta = np.array(sol["x"]).ravel()
            kkt = delta - np.clip(delta - (hess @ delta + grad), lower, upper)
            if not (np.all(np.isfinite(delta)) and np.abs(kkt).max() <= 1e-6):
                failed = True
                break
            moves = np.clip(moves + delta, -b.u_max, b.u_max)
            if np.abs(delta).max() < 1e-4:
                break
        u_seq = (self.expand @ moves).reshape(b.horizon, 4)
        return u_seq[0].copy(), u_seq, failed

    def step_control(self, r, y) -> np.ndarray:
        """One sample: the command (V) for r, y (rad), the state committed."""
        b, s = self.b, self.state
        r, y = np.asarray(r, float), np.asarray(y, float)
        if s["count"] > 0:
            tf = b.velocity_filter
            qd = (tf * s["qd_est"] + (y - s["y_prev"])) / (tf + b.ts)
        else:
            qd = np.zeros(4)
        s["y_prev"], s["qd_est"] = y.copy(), qd
        if s["count"] % b.samples_per_decision == 0:
            x0 = np.concatenate([y, qd])
            if s["count"] > 0:
                change = np.linalg.lstsq(s["b_pred"], x0 - s["x_pred"], rcond=None)[0]
                s["d_est"] = s["d_est"] + b.disturbance_gain * change
            u, self.warm, failed = self._solve(x0, r, s["d_est"])
            s["x_pred"], _, s["b_pred"] = self._predict(x0, u + s["d_est"])
            s["failures"] += int(failed)
            s["u_held"] = u
        s["count"] += 1
        return s["u_held"].copy()
