"""Constrained nonlinear MPC of the arm with CasADi, a MIMO baseline with an optimiser inside.

Every ``decision_period`` (default 20 ms, 20 samples of Ts = 1 ms) the block solves

.. math::

    \\min_{u_0..u_{N-1}} \\sum_{i=1}^{N} \\Big[\\frac{\\|q_i - r\\|^2}{e_{max}^2}
        + \\frac{\\|\\dot q_i\\|^2}{\\dot q_{max}^2}\\Big]
        + \\sum_{i=0}^{N-1} \\frac{\\|u_i - u_{hold}(r)\\|^2}{u_{max}^2}
    \\quad\\text{s.t.}\\quad x_{i+1} = F(x_i, u_i),\\ x_0 = \\hat x,\\ |u_i| \\le u_{max},

over the horizon of N = ``horizon`` decision periods (default 15: 0.3 s), by multiple
shooting, and applies :math:`u_0`, held until the next decision. :math:`F` integrates the
nominal quasi-static arm (:meth:`~nnpid_cosim.plants.arm.ArmModel.rhs_quasi_static`, no
payload) over one decision period with ``substeps`` RK4 steps (default 10 of 2 ms: the
fastest mechanical mode, :math:`(kN)^2/(R M_{11})` = 1150 1/s, needs
:math:`h < 2.78/1150` s); :math:`u_{hold}(r)` is the model's holding command at the
reference. The weights are Bryson's, as ``lqr-i``'s: :math:`e_{max}` = 5 deg,
:math:`\\dot q_{max}` = 3.16 rad/s (the no-load joint speed), :math:`u_{max}` = 5 V.

The state estimate :math:`\\hat x = (y, \\hat{\\dot q})` is the measured angles and the
filtered-difference velocity of the other baselines
(:func:`~nnpid_cosim.controllers.laws.arm_base.velocity_estimate`, T_f = 5 ms), updated every
sample. The NLP is solved by CasADi's ``sqpmethod`` with the ``qrqp`` QP solver (exact
Hessian), warm-started from the previous solution shifted by one period; the first decision
starts from the held state. A decision whose solver does not report success still applies
its last iterate, clipped to the bounds, and counts in the diagnostic ``failures``.

The law is an optimisation, not a CasADi step: the block runs in the Python master only
(``mode="normal"``), and ``build-fmu --controller nmpc`` is refused.
"""

from __future__ import annotations

from collections.abc import Mapping

import casadi as ca
import numpy as np

from nnpid_cosim.blocks.base import Block, Port
from nnpid_cosim.plants.arm import shared_model
from nnpid_cosim.plants.parameters import ArmParameters

from .arm_controller import DEFAULT_VELOCITY_FILTER
from .base import DEFAULT_TS, DEFAULT_U_MAX, N_JOINTS

__all__ = ["NMPC"]

_N_X = 2 * N_JOINTS


def _check(value, name: str, unit: str, integer: bool = False, minimum: float = 0.0):
    ok = (
        isinstance(value, (int, np.integer))
        if integer
        else isinstance(value, (int, float, np.floating, np.integer))
    )
    if isinstance(value, bool) or not ok or not np.isfinite(value) or value <= minimum:
        kind = "an int" if integer else "a number"
        raise ValueError(f"{name} must be {kind} > {minimum:g} {unit}, got {value!r}")
    return int(value) if integer else float(value)


class NMPC(Block):
    """Nonlinear MPC (see the module docstring), a block with ports r, y (rad) -> u (V).

    Parameters
    ----------
    decision_period : float
        Time between two solves (s), a multiple of ``ts``. Default 0.02.
    horizon : int
        Number of decision periods predicted. Default 15 (0.3 s).
    angle_tolerance : float
        e_max of the angle weight (rad). Default 5 deg.
    velocity_tolerance : float
        qd_max of the velocity weight (rad/s). Default 3.16.
    substeps : int
        RK4 steps per decision period. Default 10.
    max_iterations : int
        SQP iterations per decision. Default 10.
    model : ArmParameters, optional
        The plant assumed (default the benchmark arm, no payload), kept on every task.
    velocity_filter : float
        T_f of the velocity estimate (s). Default 5e-3.
    ts : float
        Sample period of the estimator (s). Default 1e-3.
    u_max : float
        Command bound (V). Default 5.
    seed : int or None
        Unused (deterministic).
    """

    input_ports = {
        "r": Port(N_JOINTS, "rad", "reference joint angles"),
        "y": Port(N_JOINTS, "rad", "measured joint angles"),
    }
    output_ports = {"u": Port(N_JOINTS, "V", "drive commands, |u| <= u_max")}
    direct_feedthrough = True

    def __init__(
        self,
        decision_period: float = 0.02,
        horizon: int = 15,
        angle_tolerance: float = 0.0872664626,
        velocity_tolerance: float = 3.16,
        *,
        substeps: int = 10,
        max_iterations: int = 10,
        model: ArmParameters | None = None,
        velocity_filter: float = DEFAULT_VELOCITY_FILTER,
        ts: float = DEFAULT_TS,
        u_max: float = DEFAULT_U_MAX,
        hessian: str = "limited-memory",
        seed: int | None = None,
    ) -> None:
        if hessian not in ("exact", "limited-memory"):
            raise ValueError(f"hessian must be 'exact' or 'limited-memory', got {hessian!r}")
        self.ts = _check(ts, "ts", "s")
        self.decision_period = _check(decision_period, "decision_period", "s")
        ratio = self.decision_period / self.ts
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"decision_period = {decision_period!r} s must be a whole "
                             f"multiple of ts = {ts!r} s")  # fmt: skip
        self.samples_per_decision = int(round(ratio))
        self.horizon = _check(horizon, "horizon", "decision periods", integer=True)
        self.angle_tolerance = _check(angle_tolerance, "angle_tolerance", "rad")
        self.velocity_tolerance = _check(velocity_tolerance, "velocity_tolerance", "rad/s")
        self.substeps = _check(substeps, "substeps", "RK4 steps", integer=True)
        self.max_iterations = _check(max_iterations, "max_iterations", "", integer=True)
        self.velocity_filter = _check(velocity_filter, "velocity_filter", "s", minimum=-1e-300)
        self.u_max = _check(u_max, "u_max", "V")
        model = ArmParameters() if model is None else model
        if not isinstance(model, ArmParameters):
            raise ValueError(f"model must be an ArmParameters, got {type(model).__name__}")
        self.model = model
        self.hessian = hessian
        self.seed = seed
        self.sample_period = self.ts
        self._solver = None
        self.initialize(0.0)

    # -- the NLP ---------------------------------------------------------------------------
    def _build(self) -> None:
        arm = shared_model()
        n, dt = self.horizon, self.decision_period
        x, u = ca.SX.sym("x", _N_X), ca.SX.sym("u", N_JOINTS)
        p = self.model.to_vector()
        f = ca.Function("f", [x, u], [arm.rhs_quasi_static(x, u, ca.SX.zeros(N_JOINTS), p)])
        h = dt / self.substeps
        xe = x
        for _ in range(self.substeps):
            k1 = f(xe, u)
            k2 = f(xe + h / 2 * k1, u)
            k3 = f(xe + h / 2 * k2, u)
            k4 = f(xe + h * k3, u)
            xe = xe + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        step = ca.Function("F", [x, u], [xe]).map(n)
        stride = _N_X + N_JOINTS
        w = ca.MX.sym("w", n * stride + _N_X)
        blocks = ca.reshape(w[: n * stride], stride, n)
        xs, us = ca.horzcat(blocks[:_N_X, :], w[n * stride :]), blocks[_N_X:, :]
        x0, r = ca.MX.sym("x0", _N_X), ca.MX.sym("r", N_JOINTS)
        r_sx = ca.SX.sym("r", N_JOINTS)
        k, resistance, _ = arm.motor_constants(p)
        drive = self.model.command_limit / self.model.supply_voltage
        hold = ca.Function("hold", [r_sx], [drive * resistance * arm.gravity_torque(r_sx, p)
                                            / (self.model.gear_ratio * k)])  # fmt: skip
        du = us - ca.repmat(hold(r), 1, n)
        e = xs[:N_JOINTS, 1:] - ca.repmat(r, 1, n)
        cost = (ca.sumsqr(du) / self.u_max**2 + ca.sumsqr(e) / self.angle_tolerance**2
                + ca.sumsqr(xs[N_JOINTS:, 1:]) / self.velocity_tolerance**2)  # fmt: skip
        g = ca.vertcat(xs[:, 0] - x0, ca.vec(xs[:, 1:] - step(xs[:, :-1], us)))
        nlp = {"x": w, "p": ca.vertcat(x0, r), "f": cost, "g": g}
        opts = {"qpsol": "qrqp", "print_header": False, "print_iteration": False,
                "print_time": False, "print_status": False, "max_iter": self.max_iterations,
                "hessian_approximation": self.hessian,
                "qpsol_options": {"print_iter": False, "print_header": False,
                                  "error_on_fail": False},
                "error_on_fail": False}  # fmt: skip
        self._solver = ca.nlpsol("nmpc", "sqpmethod", nlp, opts)
        lbw, ubw = [], []
        for _ in range(n):
            lbw += [-np.inf] * _N_X + [-self.u_max] * N_JOINTS
            ubw += [np.inf] * _N_X + [self.u_max] * N_JOINTS
        lbw += [-np.inf] * _N_X
        ubw += [np.inf] * _N_X
        self._bounds = (np.array(lbw), np.array(ubw))
        self._n_g = int(nlp["g"].numel())
        self._stride = _N_X + N_JOINTS

    def _solve(self, x0: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, dict, bool]:
        if self._solver is None:
            self._build()
        lbw, ubw = self._bounds
        warm = self._warm
        if warm is None:
            w0 = np.tile(np.concatenate([x0, np.zeros(N_JOINTS)]), self.horizon)
            w0 = np.concatenate([w0, x0])
            lam_x, lam_g = np.zeros(len(w0)), np.zeros(self._n_g)
        else:
            s = self._stride
            w0 = np.concatenate([warm["x"][s:], warm["x"][-s:]])  # shift by one period
            w0[:_N_X] = x0
            lam_x, lam_g = warm["lam_x"], warm["lam_g"]
        sol = self._solver(x0=w0, p=np.concatenate([x0, r]), lbx=lbw, ubx=ubw, lbg=0.0, ubg=0.0,
                           lam_x0=lam_x, lam_g0=lam_g)  # fmt: skip
        ok = bool(self._solver.stats()["success"])
        new = {k: np.asarray(sol[k], dtype=float).reshape(-1) for k in ("x", "lam_x", "lam_g")}
        u = np.clip(new["x"][_N_X : _N_X + N_JOINTS], -self.u_max, self.u_max)
        return u, new, ok

    # -- block life cycle ------------------------------------------------------------------
    def initialize(self, t0: float = 0.0) -> None:
        """Reset the estimator, the held command and the warm start."""
        self._state = {
            "y_prev": np.zeros(N_JOINTS), "qd_est": np.zeros(N_JOINTS), "started": np.zeros(1),
            "u_held": np.zeros(N_JOINTS), "count": np.zeros(1), "failures": np.zeros(1),
        }  # fmt: skip
        self._warm = None
        self._pending = None

    @property
    def state(self) -> Mapping[str, np.ndarray]:
        """The committed state (estimator memories, held command, sample count, failures)."""
        return self._state

    def _compute(self, r: np.ndarray, y: np.ndarray):
        s = self._state
        if s["started"][0] > 0:
            tf = self.velocity_filter
            qd = (tf * s["qd_est"] + (y - s["y_prev"])) / (tf + self.ts)
        else:
            qd = np.zeros(N_JOINTS)
        new = {"y_prev": y.copy(), "qd_est": qd, "started": np.ones(1),
               "count": s["count"] + 1, "failures": s["failures"].copy()}  # fmt: skip
        warm = self._warm
        if int(s["count"][0]) % self.samples_per_decision == 0:
            u, warm, ok = self._solve(np.concatenate([y, qd]), r)
            if not ok:
                new["failures"] = new["failures"] + 1
        else:
            u = s["u_held"].copy()
        new["u_held"] = u
        return u, new, warm

    def _inputs(self, inputs) -> tuple[np.ndarray, np.ndarray]:
        out = []
        for name in ("r", "y"):
            v = np.asarray(inputs[name], dtype=float).reshape(-1)
            if v.shape != (N_JOINTS,):
                raise ValueError(f"input {name} must have {N_JOINTS} entries (one per joint), "
                                 f"got {v.shape}")  # fmt: skip
            out.append(v)
        return out[0], out[1]

    def outputs(self, t: float, inputs) -> dict[str, np.ndarray]:
        """The command u (V) for r, y (rad) at t; solves the NLP on a decision sample.

        A NaN in r or y gives a NaN command (the master reports it); nothing is solved.
        """
        if inputs is None:
            raise ValueError("NMPC has direct feedthrough and needs inputs")
        r, y = self._inputs(inputs)
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(y))):
            return {"u": np.full(N_JOINTS, np.nan)}
        u, new, warm = self._compute(r, y)
        self._pending = (t, r.copy(), y.copy(), new, warm)
        return {"u": u.copy()}

    def step(self, t: float, h: float, inputs) -> None:
        """Commit the sample computed by :meth:`outputs` (recomputed if the inputs differ)."""
        r, y = self._inputs(inputs)
        pend = self._pending
        if (
            pend is None
            or pend[0] != t
            or not (np.array_equal(pend[1], r) and np.array_equal(pend[2], y))
        ):
            _, new, warm = self._compute(r, y)
        else:
            new, warm = pend[3], pend[4]
        self._state, self._warm, self._pending = new, warm, None

    def step_control(self, r, y) -> np.ndarray:
        """Compute the command for r, y (rad) and commit; return u (V)."""
        u = self.outputs(0.0, {"r": r, "y": y})["u"]
        self.step(0.0, self.ts, {"r": r, "y": y})
        return u

    # -- diagnostics -----------------------------------------------------------------------
    @property
    def diagnostic_names(self) -> tuple[str, ...]:
        """``qd_est[1]`` .. ``qd_est[4]`` and ``failures[1]`` .. ``failures[4]``."""
        return tuple(f"{k}[{j + 1}]" for k in ("qd_est", "failures") for j in range(N_JOINTS))

    @property
    def diagnostics(self) -> dict[str, float]:
        """The velocity estimate (rad/s) and the number of unsuccessful solves (so far)."""
        values = np.concatenate([self._state["qd_est"], np.repeat(self._state["failures"], 4)])
        return dict(zip(self.diagnostic_names, values.tolist(), strict=True))

    def __getstate__(self) -> dict:
        """Pickling: the solver is rebuilt on first use."""
        d = self.__dict__.copy()
        d["_solver"] = None
        return d
