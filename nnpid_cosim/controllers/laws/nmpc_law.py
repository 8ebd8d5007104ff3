"""The CasADi step of the nonlinear MPC: estimator, disturbance update and Gauss-Newton SQP.

The whole sample step of :class:`~nnpid_cosim.controllers.nmpc.NMPC` as one MX function with
the MIMO law signature of :mod:`.arm_base`, ``(x, r, y, p) -> (x_next, u, diag)``, so that
the block, its compiled backend, the accelerated loop and ``run_batch`` run it as they run
every other law. The equations are in the class's module docstring; this module builds them:

- every sample the velocity estimate (:func:`~.arm_base.velocity_estimate`); a NaN or Inf
  in ``r`` or ``y`` makes the command NaN on every joint;
- on a decision sample (the sample count a multiple of the samples per decision) a
  conditional call (``casadi.Function.if_else``: only the taken branch is evaluated) of the
  decision, else the held command;
- the decision: the disturbance update :math:`\\hat d \\leftarrow \\hat d + \\gamma
  (B^T B)^{-1} B^T (\\hat x - x_{pred})` (not on the first decision), the holding command,
  the warm start (the previous plan shifted by one decision period, or the holding command
  the first time), then ``max_iterations`` Gauss-Newton iterations, each after the first
  evaluated only while the previous one succeeded and moved some command by 1e-4 V or more;
- an iteration: single shooting over the horizon with the prediction step
  :math:`F(x, u, p_m) \\to (x^+, \\partial x^+/\\partial x, \\partial x^+/\\partial u)` (of
  the assumed model's parameters :math:`p_m`, its substeps one SX function), the sensitivities
  :math:`S_{i+1} = A_i S_i + B_i E_i` of the states to the blocked moves, and one box QP
  :math:`\\min_\\Delta \\tfrac12 \\Delta^T J^T J \\Delta + (J^T \\rho)^T \\Delta`,
  :math:`-u_{max} - m \\le \\Delta \\le u_{max} - m`, solved by CasADi's ``qrqp`` (generated
  to C with the rest). The iteration fails, and leaves the moves as they were, when the QP's
  step is not finite or violates its optimality conditions: the projected-gradient residual
  :math:`\\|\\Delta - \\mathrm{clip}(\\Delta - (H\\Delta + g), l, u)\\|_\\infty` above
  :data:`KKT_TOLERANCE`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from nnpid_cosim.constants import N_JOINTS
from nnpid_cosim.plants.arm import shared_model
from nnpid_cosim.plants.parameters import PARAMETER_NAMES

from .arm_base import ArmLawSpec, velocity_estimate, velocity_params
from .base import _Param
from .baseline_laws import _model_params

__all__ = ["KKT_TOLERANCE", "STEP_TOLERANCE", "nmpc_spec"]

INF = float("inf")
_N_X = 2 * N_JOINTS

#: largest projected-gradient residual (V) of a QP solution that counts as solved
KKT_TOLERANCE = 1e-6
#: an iteration that moves no command by this much (V) ends the decision's SQP
STEP_TOLERANCE = 1e-4


def _clip(v, low, high):
    return ca.fmin(ca.fmax(v, low), high)


def _prediction_functions(substeps: int, decision_period: float) -> tuple[ca.Function, ...]:
    """``F(x, u, p_m) -> (x_next, A, B)`` over a decision period and ``hold(r, p_m) -> u``.

    ``F`` chains ``substeps`` calls of one substep's SX function with its own Jacobians
    (:math:`A = A_s \\cdots A_1`, :math:`B = \\sum_k A_s \\cdots A_{k+1} B_k`): the C of one
    substep is generated once, a tenth of the composed step's."""
    arm = shared_model()
    x, u = ca.SX.sym("x", _N_X), ca.SX.sym("u", N_JOINTS)
    pm = ca.SX.sym("pm", len(PARAMETER_NAMES))
    par = dict(zip(PARAMETER_NAMES, ca.vertsplit(pm), strict=True))
    k, resistance, b_m = arm.motor_constants(pm)
    n, eta = par["gear_ratio"], par["gear_efficiency"]
    damping = eta * (k * n) ** 2 / resistance + n * n * b_m
    drive = par["supply_voltage"] / par["command_limit"]
    h = decision_period / substeps
    q, qd = x[:N_JOINTS], x[N_JOINTS:]
    mass = arm.mass_matrix(q, pm)
    force = eta * n * k / resistance * drive * u - arm.coriolis(q, qd, pm)
    force = force - arm.gravity_torque(q, pm)
    qd_next = ca.solve(mass + h * damping * ca.SX.eye(N_JOINTS), mass @ qd + h * force)
    x_sub = ca.vertcat(q + h * qd_next, qd_next)
    substep = ca.Function(
        "nmpc_substep", [x, u, pm],
        [x_sub, ca.densify(ca.jacobian(x_sub, x)), ca.densify(ca.jacobian(x_sub, u))],
        {"cse": True},
    )  # fmt: skip
    xm, um, pmm = ca.MX.sym("x", _N_X), ca.MX.sym("u", N_JOINTS), ca.MX.sym("pm", pm.numel())
    a_total, b_total, xk = ca.MX.eye(_N_X), ca.MX.zeros(_N_X, N_JOINTS), xm
    for _ in range(substeps):
        xk, a, b = substep(xk, um, pmm)
        a_total, b_total = a @ a_total, a @ b_total + b
    step = ca.Function("nmpc_predict", [xm, um, pmm], [xk, a_total, b_total])
    r = ca.SX.sym("r", N_JOINTS)
    hold = ca.Function(
        "nmpc_hold", [r, pm], [arm.gravity_torque(r, pm) * resistance / (eta * n * k * drive)]
    )
    return step, hold


def _disturbance_function() -> ca.Function:
    """``(d, x0, x_pred, b_pred, gamma, first) -> d_next`` (the least-squares update)."""
    d, x0 = ca.SX.sym("d", N_JOINTS), ca.SX.sym("x0", _N_X)
    x_pred, b_pred = ca.SX.sym("x_pred", _N_X), ca.SX.sym("b_pred", _N_X * N_JOINTS)
    gamma, first = ca.SX.sym("gamma"), ca.SX.sym("first")
    # before the first decision b_pred is zero: solve with [I; 0] there (the result is not
    # used), so that no division by zero is evaluated
    b = ca.reshape(b_pred, _N_X, N_JOINTS) + first * ca.DM(np.eye(_N_X, N_JOINTS))
    change = ca.solve(b.T @ b, b.T @ (x0 - x_pred))
    return ca.Function(
        "nmpc_disturbance", [d, x0, x_pred, b_pred, gamma, first],
        [ca.if_else(first > 0.0, d, d + gamma * change)],
    )  # fmt: skip


def _iteration_functions(blocks: tuple[int, ...], step: ca.Function) -> tuple[ca.Function, ...]:
    """One Gauss-Newton iteration ``(moves, x0, r, u_hold, d, pm, prm) -> (moves, ok, small)``
    and its skipped twin (the same signature, the moves unchanged)."""
    horizon, n_moves = sum(blocks), len(blocks)
    n_u = N_JOINTS * n_moves
    owner = np.repeat(np.arange(n_moves), blocks)
    moves, x0 = ca.MX.sym("moves", n_u), ca.MX.sym("x0", _N_X)
    r, u_hold = ca.MX.sym("r", N_JOINTS), ca.MX.sym("u_hold", N_JOINTS)
    d = ca.MX.sym("d", N_JOINTS)
    pm, prm = ca.MX.sym("pm", len(PARAMETER_NAMES)), ca.MX.sym("prm", 3)
    u_max, angle_tolerance, velocity_tolerance = ca.vertsplit(prm)
    scale = ca.vertcat(ca.repmat(1.0 / angle_tolerance, N_JOINTS, 1),
                       ca.repmat(1.0 / velocity_tolerance, N_JOINTS, 1))  # fmt: skip
    target = ca.vertcat(r, ca.DM.zeros(N_JOINTS))
    split = ca.vertsplit(moves, N_JOINTS)
    x, sens = x0, ca.MX.zeros(_N_X, n_u)
    residuals, jacobians = [], []
    for i in range(horizon):
        x, a, b = step(x, split[owner[i]] + d, pm)
        select = np.zeros((N_JOINTS, n_u))
        select[:, N_JOINTS * owner[i] : N_JOINTS * (owner[i] + 1)] = np.eye(N_JOINTS)
        sens = a @ sens + b @ ca.DM(select)
        residuals.append((x - target) * scale)
        jacobians.append(ca.diag(scale) @ sens)
    expand = ca.DM(np.kron(np.eye(n_moves)[owner], np.eye(N_JOINTS)))
    residuals.append((expand @ moves - ca.repmat(u_hold, horizon, 1)) / u_max)
    jacobians.append(expand / u_max)
    jac, res = ca.vertcat(*jacobians), ca.vertcat(*residuals)
    hessian, gradient = jac.T @ jac, jac.T @ res
    qp = ca.conic("nmpc_qp", "qrqp", {"h": ca.Sparsity.dense(n_u, n_u), "a": ca.Sparsity(0, n_u)},
                  {"print_iter": False, "print_header": False, "error_on_fail": False})  # fmt: skip
    lower, upper = -u_max - moves, u_max - moves
    delta = qp(h=hessian, g=gradient, lbx=lower, ubx=upper, x0=ca.DM.zeros(n_u))["x"]
    kkt = delta - _clip(delta - (hessian @ delta + gradient), lower, upper)
    # finite: a NaN or Inf anywhere in the step or its residual makes the sum not < inf
    size = ca.sum1(ca.fabs(delta)) + ca.sum1(ca.fabs(kkt))
    ok = ca.logic_and(size < INF, ca.mmax(ca.fabs(kkt)) <= KKT_TOLERANCE)
    moved = _clip(moves + delta, -u_max, u_max)
    small = ca.mmax(ca.fabs(delta)) < STEP_TOLERANCE
    names = ["moves", "x0", "r", "u_hold", "d", "pm", "prm"]
    iterate = ca.Function(
        "nmpc_iteration", [moves, x0, r, u_hold, d, pm, prm],
        [ca.if_else(ok, moved, moves), ok, small], names, ["moves_next", "ok", "small"],
    )  # fmt: skip
    skip = ca.Function(
        "nmpc_skip", [moves, x0, r, u_hold, d, pm, prm],
        [moves, ca.MX(1.0), ca.MX(1.0)], names, ["moves_next", "ok", "small"],
    )  # fmt: skip
    return iterate, skip


def _decision_function(structure: tuple) -> ca.Function:
    """``(x0, r, d, x_pred, b_pred, plan, count, u_held, failures, pm, prm) -> (u, d, x_pred,
    b_pred, plan, failures)`` of a decision sample."""
    samples, blocks, substeps, max_iterations, decision_period = structure
    step, hold = _prediction_functions(substeps, decision_period)
    disturbance = _disturbance_function()
    iterate, skip = _iteration_functions(blocks, step)
    guarded = ca.Function.if_else("nmpc_guarded_iteration", iterate, skip)
    horizon, n_moves = sum(blocks), len(blocks)
    n_u = N_JOINTS * n_moves
    syms = _decision_symbols(n_u)
    x0, r, d, x_pred, b_pred, plan, count, _, failures, pm, prm = syms
    u_max, angle_tolerance, velocity_tolerance, gamma = ca.vertsplit(prm)
    first = count == 0.0
    d_next = disturbance(d, x0, x_pred, b_pred, gamma, first)
    u_hold = _clip(hold(r, pm) - d_next, -u_max, u_max)
    moves = ca.if_else(first, ca.repmat(u_hold, n_moves, 1), plan)
    weights = ca.vertcat(u_max, angle_tolerance, velocity_tolerance)
    active, failed = ca.MX(1.0), ca.MX(0.0)
    for i in range(max_iterations):
        args = (moves, x0, r, u_hold, d_next, pm, weights)
        moves, ok, small = iterate(*args) if i == 0 else guarded(active, *args)
        failed = ca.logic_or(failed, ca.logic_not(ok))
        active = ca.logic_and(active, ca.logic_and(ok, ca.logic_not(small)))
    # the warm start of the next decision: the plan shifted by one period, read at the
    # first period of each move
    owner = np.repeat(np.arange(n_moves), blocks)
    starts = np.cumsum([0, *blocks[:-1]])
    shifted = [owner[min(s + 1, horizon - 1)] for s in starts]
    split = ca.vertsplit(moves, N_JOINTS)
    plan_next = ca.vertcat(*[split[j] for j in shifted])
    u = split[0]
    x_next_pred, _, b_next = step(x0, u + d_next, pm)
    outputs = [u, d_next, x_next_pred, ca.vec(b_next), plan_next, failures + failed]
    return ca.Function("nmpc_decision", list(syms), outputs)


def _decision_symbols(n_u: int) -> tuple[ca.MX, ...]:
    return (
        ca.MX.sym("x0", _N_X), ca.MX.sym("r", N_JOINTS), ca.MX.sym("d", N_JOINTS),
        ca.MX.sym("x_pred", _N_X), ca.MX.sym("b_pred", _N_X * N_JOINTS),
        ca.MX.sym("plan", n_u), ca.MX.sym("count"), ca.MX.sym("u_held", N_JOINTS),
        ca.MX.sym("failures"), ca.MX.sym("pm", len(PARAMETER_NAMES)), ca.MX.sym("prm", 4),
    )  # fmt: skip


def _hold_function(n_u: int) -> ca.Function:
    """The non-decision sample: the held command, everything else unchanged."""
    x0, r, d, x_pred, b_pred, plan, count, u_held, failures, pm, prm = syms = _decision_symbols(n_u)
    return ca.Function("nmpc_held", list(syms), [u_held, d, x_pred, b_pred, plan, failures])


_SAMPLE_FUNCTIONS: dict[tuple, ca.Function] = {}


def _sample_function(structure: tuple) -> ca.Function:
    """The decision or the held command, by a condition input (built once per structure)."""
    function = _SAMPLE_FUNCTIONS.get(structure)
    if function is None:
        n_u = N_JOINTS * len(structure[1])
        function = ca.Function.if_else(
            "nmpc_sample", _decision_function(structure), _hold_function(n_u)
        )
        _SAMPLE_FUNCTIONS[structure] = function
    return function


def nmpc_spec(ctrl) -> ArmLawSpec:
    """The law of a :class:`~nnpid_cosim.controllers.nmpc.NMPC`."""
    params = [
        *velocity_params(ctrl.ts, ctrl.velocity_filter, ctrl.u_max),
        _Param("angle_tolerance", ctrl.angle_tolerance, "rad", 0.0, INF,
               "e_max of the angle weight (Bryson)", lower_open=True),
        _Param("velocity_tolerance", ctrl.velocity_tolerance, "rad/s", 0.0, INF,
               "qd_max of the velocity weight (Bryson)", lower_open=True),
        _Param("disturbance_gain", ctrl.disturbance_gain, "1", 0.0, INF,
               "gain gamma of the input-disturbance update"),
        *_model_params(ctrl.model.to_vector()),
    ]  # fmt: skip
    structure = (ctrl.samples_per_decision, ctrl.blocks, ctrl.substeps, ctrl.max_iterations,
                 ctrl.decision_period)  # fmt: skip
    sample = _sample_function(structure)

    def step(state, r, y, p):
        qd, new = velocity_estimate(state, y, p)
        count = state["count"]
        decide = ca.fmod(count, float(ctrl.samples_per_decision)) == 0.0
        pm = ca.vertcat(*[p[f"model_{name}"] for name in PARAMETER_NAMES])
        prm = ca.vertcat(p["u_max"], p["angle_tolerance"], p["velocity_tolerance"],
                         p["disturbance_gain"])  # fmt: skip
        u, d, x_pred, b_pred, plan, failures = sample(
            decide, ca.vertcat(y, qd), r, state["d_est"], state["x_pred"], state["b_pred"],
            state["plan"], count, state["u_held"], state["failures"], pm, prm,
        )  # fmt: skip
        new.update(u_held=u, count=count + 1.0, failures=failures, d_est=d, x_pred=x_pred,
                   b_pred=b_pred, plan=plan)  # fmt: skip
        # a NaN or Inf in r or y gives a NaN command on every joint (the master reports it)
        finite = ca.fabs(ca.sum1(r) + ca.sum1(y)) < INF
        u = ca.if_else(finite, u, ca.DM.nan(N_JOINTS))
        return new, u, {"qd_est": qd, "failures": ca.repmat(failures, N_JOINTS, 1)}

    return ArmLawSpec(
        name="nmpc",
        layout=ctrl._layout(),
        params=params,
        diagnostics=["qd_est", "failures"],
        step=step,
        cache_key=("nmpc", structure),
        symbols="MX",
    )
