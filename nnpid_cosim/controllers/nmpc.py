"""Constrained nonlinear MPC of the arm with CasADi, a MIMO baseline with an optimiser inside.

Every ``decision_period`` (default 20 ms, 20 samples of Ts = 1 ms) the block solves

.. math::

    \\min_{u_0..u_{N-1}} \\sum_{i=1}^{N} \\Big[\\frac{\\|q_i - r\\|^2}{e_{max}^2}
        + \\frac{\\|\\dot q_i\\|^2}{\\dot q_{max}^2}\\Big]
        + \\sum_{i=0}^{N-1} \\frac{\\|u_i - u_{ss}\\|^2}{u_{max}^2}
    \\quad\\text{s.t.}\\quad x_{i+1} = F(x_i, u_i + \\hat d),\\ x_0 = \\hat x,\\
    |u_i| \\le u_{max},

over N = ``horizon`` decision periods (default 15: 0.3 s), and applies :math:`u_0`, held
until the next decision. The weights are Bryson's, as ``lqr-i``'s: :math:`e_{max}` = 5 deg,
:math:`\\dot q_{max}` = 3.16 rad/s (the no-load joint speed), :math:`u_{max}` = 5 V;
:math:`u_{ss} = u_{hold}(r) - \\hat d` is the model's holding command at the reference less
the disturbance estimate.

Model. :math:`F` steps the nominal quasi-static arm (no payload, the CasADi model of
:mod:`nnpid_cosim.plants.arm`: :math:`M\\ddot q + c + G = (\\eta Nk/R)(V_s/u_{max})u - D\\dot q`,
:math:`D = \\eta (kN)^2/R + N^2 b_m`, :math:`\\eta` the model's gear efficiency, 1) over one
decision period with ``substeps`` (default 4)
linearly implicit Euler steps of h = 5 ms,

.. math::

    (M + hD)\\,\\dot q^{+} = M\\dot q + h\\big[(\\eta Nk/R)(V_s/u_{max})u - c - G\\big],\\qquad
    q^{+} = q + h\\dot q^{+},

implicit in the electrical damping :math:`D` (about 1000 times the link inertia of joints
1 and 4 per second: an explicit step would need h < 2 ms). ``F`` and its Jacobians are one
CasADi function compiled to C (cached on disk like the laws).

Solver. Single shooting with input blocking (``blocks``, default (1, 1, 2, 3, 4, 4)
decision periods per move: 6 moves, 24 unknowns), Gauss-Newton SQP: at most
``max_iterations`` (default 2) box-constrained QPs :math:`\\min \\|J\\Delta + \\rho\\|^2`,
:math:`|u + \\Delta| \\le u_{max}`, solved by CasADi's ``qrqp``, each from the plan of the
previous decision shifted by one period (warm start; the first decision starts from
:math:`u_{ss}`). A decision whose QP fails applies its last iterate (clipped) and counts in
the diagnostic ``failures``.

State estimate and offset-free action. :math:`\\hat x = (y, \\hat{\\dot q})`, the measured
angles and the filtered-difference velocity of the other baselines (T_f = 5 ms,
:func:`~nnpid_cosim.controllers.laws.arm_base.velocity_estimate`), updated every sample. The
input disturbance :math:`\\hat d` (V) is updated at every decision from the last prediction:
:math:`\\hat d \\leftarrow \\hat d + \\gamma B^{+}(\\hat x - F(\\hat x_{prev}, u_{prev} +
\\hat d))` with :math:`B = \\partial F/\\partial u` and :math:`\\gamma` =
``disturbance_gain`` (0.3), so a payload the model does not know leaves no steady-state
error.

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

#: (model, decision period, substeps, moves) -> the prediction step, the holding command and
#: the QP solver, built once per process (:meth:`NMPC._build`)
_BUILT: dict[tuple, tuple] = {}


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
        blocks: tuple[int, ...] = (1, 1, 2, 3, 4, 4),
        substeps: int = 4,
        disturbance_gain: float = 0.3,
        max_iterations: int = 2,
        model: ArmParameters | None = None,
        velocity_filter: float = DEFAULT_VELOCITY_FILTER,
        ts: float = DEFAULT_TS,
        u_max: float = DEFAULT_U_MAX,
        seed: int | None = None,
    ) -> None:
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
        self.disturbance_gain = _check(disturbance_gain, "disturbance_gain", "", minimum=-1e-300)
        blocks = tuple(blocks)
        whole = all(isinstance(b, (int, np.integer)) and not isinstance(b, bool) and b >= 1
                    for b in blocks)  # fmt: skip
        if not blocks or not whole or sum(blocks) != self.horizon:
            raise ValueError(f"blocks must be whole numbers >= 1 of decision periods that add "
                             f"up to horizon = {self.horizon}, got {blocks!r}")  # fmt: skip
        self.blocks = tuple(int(b) for b in blocks)
        self.velocity_filter = _check(velocity_filter, "velocity_filter", "s", minimum=-1e-300)
        self.u_max = _check(u_max, "u_max", "V")
        model = ArmParameters() if model is None else model
        if not isinstance(model, ArmParameters):
            raise ValueError(f"model must be an ArmParameters, got {type(model).__name__}")
        self.model = model
        self.seed = seed
        self.sample_period = self.ts
        self._built = False
        self._pending: tuple | None = None
        self._warm: np.ndarray | None = None
        self.initialize(0.0)

    # -- the prediction model and the Gauss-Newton QP ----------------------------------------
    def _build(self) -> None:
        """Compile ``F(x, u) -> (x_next, dF/dx, dF/du)`` and make the QP solver: once per
        process for each model and discretisation (:data:`_BUILT`), since generating the C
        source only to find its cached library costs half a second, a quarter of a run."""
        key = (repr(self.model), self.decision_period, self.substeps, len(self.blocks))
        built = _BUILT.get(key)
        if built is None:
            built = _BUILT[key] = self._make_functions()
        step, self._hold, self._qp = built
        self._step = step.clone()
        # input blocking: move i is held over blocks[i] decision periods
        starts = np.cumsum([0, *self.blocks[:-1]])
        owner = np.searchsorted(starts, np.arange(self.horizon), side="right") - 1
        self._expand = np.kron(np.eye(len(self.blocks))[owner], np.eye(N_JOINTS))
        self._starts = starts
        self._built = True

    def _make_functions(self) -> tuple:
        """(the compiled prediction step, the holding command, the QP solver)."""
        from nnpid_cosim.plants.compiled import compile_function

        arm, p = shared_model(), self.model.to_vector()
        x, u = ca.SX.sym("x", _N_X), ca.SX.sym("u", N_JOINTS)
        k, resistance, b_m = arm.motor_constants(p)
        n, eta = self.model.gear_ratio, self.model.gear_efficiency  # eta * x is x for eta = 1
        damping = eta * (k * n) ** 2 / resistance + n * n * b_m
        drive = self.model.supply_voltage / self.model.command_limit
        h = self.decision_period / self.substeps
        q, qd = x[:N_JOINTS], x[N_JOINTS:]
        for _ in range(self.substeps):
            mass = arm.mass_matrix(q, p)
            force = (eta * n * k / resistance * drive * u - arm.coriolis(q, qd, p)
                     - arm.gravity_torque(q, p))  # fmt: skip
            qd = ca.solve(mass + h * damping * ca.SX.eye(N_JOINTS), mass @ qd + h * force)
            q = q + h * qd
        x_next = ca.vertcat(q, qd)
        step = ca.Function(
            "nmpc_step", [x, u],
            [x_next, ca.densify(ca.jacobian(x_next, x)), ca.densify(ca.jacobian(x_next, u))],
        )  # fmt: skip
        r_sym = ca.SX.sym("r", N_JOINTS)
        hold = ca.Function(
            "hold", [r_sym], [arm.gravity_torque(r_sym, p) * resistance / (eta * n * k * drive)]
        )
        n_u = N_JOINTS * len(self.blocks)
        qp = ca.conic("nmpc_qp", "qrqp", {"h": ca.Sparsity.dense(n_u, n_u),
                      "a": ca.Sparsity(0, n_u)},
                      {"print_iter": False, "print_header": False,
                       "error_on_fail": False})  # fmt: skip
        return compile_function(step, optimization="-O1"), hold, qp

    def _residuals(self, x0, r, u_seq, u_hold, d):
        """The weighted residuals of the cost and their Jacobian in ``u_seq`` (single shooting:
        the sensitivities S_i = dx_i/dU by S_{i+1} = A_i S_i + B_i E_i)."""
        n = self.horizon
        n_u = N_JOINTS * n
        scale = np.concatenate([np.full(N_JOINTS, 1 / self.angle_tolerance),
                                np.full(N_JOINTS, 1 / self.velocity_tolerance)])  # fmt: skip
        res_x, jac_x = np.empty((n, _N_X)), np.empty((n, _N_X, n_u))
        sens, x = np.zeros((_N_X, n_u)), x0
        for i in range(n):
            x_next, a, b = (np.array(v) for v in self._step(x, u_seq[i] + d))
            a, b = a.reshape(_N_X, _N_X, order="F"), b.reshape(_N_X, N_JOINTS, order="F")
            sens = a @ sens
            sens[:, N_JOINTS * i : N_JOINTS * (i + 1)] += b
            x = x_next
            res_x[i] = (x - np.concatenate([r, np.zeros(N_JOINTS)])) * scale
            jac_x[i] = sens * scale[:, None]
        res_u = (u_seq - u_hold).reshape(-1) / self.u_max
        res = np.concatenate([res_x.reshape(-1), res_u])
        jac = np.vstack([jac_x.reshape(n * _N_X, n_u), np.eye(n_u) / self.u_max])
        return res, jac

    def _solve(self, x0: np.ndarray, r: np.ndarray, d: np.ndarray):
        """Gauss-Newton SQP: ``max_iterations`` box-constrained QPs (qrqp) from the warm start;
        returns the command, the plan and whether every QP succeeded."""
        if not self._built:
            self._build()
        u_hold = np.asarray(self._hold(r), dtype=float).reshape(-1)
        u_hold = np.clip(u_hold - d, -self.u_max, self.u_max)
        if self._warm is None:
            moves = np.tile(u_hold, len(self.blocks))
        else:  # the previous plan shifted by one period, read at the starts of the blocks
            shifted = np.vstack([self._warm[1:], self._warm[-1:]])
            moves = shifted[self._starts].reshape(-1)
        ok = True
        for _ in range(self.max_iterations):
            u_seq = (self._expand @ moves).reshape(self.horizon, N_JOINTS)
            res, jac = self._residuals(x0, r, u_seq, u_hold, d)
            jac = jac @ self._expand
            sol = self._qp(h=jac.T @ jac, g=jac.T @ res, lbx=-self.u_max - moves,
                           ubx=self.u_max - moves, x0=np.zeros(moves.size))  # fmt: skip
            ok = bool(self._qp.stats()["success"])
            step = np.asarray(sol["x"], dtype=float).reshape(-1)
            if not (ok and np.all(np.isfinite(step))):
                ok = False
                break
            moves = np.clip(moves + step, -self.u_max, self.u_max)
            if np.abs(step).max() < 1e-4:
                break
        u_seq = (self._expand @ moves).reshape(self.horizon, N_JOINTS)
        return u_seq[0].copy(), u_seq, ok

    # -- block life cycle ------------------------------------------------------------------
    def initialize(self, t0: float = 0.0) -> None:
        """Reset the estimator, the held command and the warm start."""
        self._state = {
            "y_prev": np.zeros(N_JOINTS), "qd_est": np.zeros(N_JOINTS), "started": np.zeros(1),
            "u_held": np.zeros(N_JOINTS), "count": np.zeros(1), "failures": np.zeros(1),
            "d_est": np.zeros(N_JOINTS), "x_pred": np.zeros(_N_X),
            "b_pred": np.zeros(_N_X * N_JOINTS),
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
        for key in ("d_est", "x_pred", "b_pred"):
            new[key] = s[key].copy()
        warm = self._warm
        if int(s["count"][0]) % self.samples_per_decision == 0:
            x0 = np.concatenate([y, qd])
            if s["count"][0] > 0:  # the input disturbance that explains the last prediction
                b_pred = s["b_pred"].reshape(_N_X, N_JOINTS)
                change = np.linalg.lstsq(b_pred, x0 - s["x_pred"], rcond=None)[0]
                new["d_est"] = s["d_est"] + self.disturbance_gain * change
            u, warm, ok = self._solve(x0, r, new["d_est"])
            x_pred, _, b = (np.array(v) for v in self._step(x0, u + new["d_est"]))
            new["x_pred"], new["b_pred"] = x_pred, b.reshape(_N_X, N_JOINTS, order="F").ravel()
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
        d["_built"] = False
        for key in ("_step", "_hold", "_qp"):
            d.pop(key, None)
        return d
