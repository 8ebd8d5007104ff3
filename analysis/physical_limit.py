"""The physical limit: the minimum time T_min to move the arm from rest to rest with |u| <= 5 V.

For a pose change q0 -> q_ref (rad) and a payload (kg) this module solves the time-optimal
control problem

.. math::

    \\min_{T,\\,u(\\cdot)} T \\quad\\text{s.t.}\\quad
    \\dot x = f_{qs}(x, u, 0, p),\\quad x(0) = (q_0, 0),\\quad x(T) = (q_{ref}, 0),\\quad
    |u_j(t)| \\le u_{max},

where :math:`f_{qs}` is the plant's **quasi-static reduced model** ``ArmModel.rhs_quasi_static``
(state x = [q, qd], armature current i = (V_a - k N qd)/R: the armature inductance's 0.42 us
time constant is dropped, which the plant module bounds and tests), with no external torque
and the drive's command limit u_max = ``params.command_limit`` (5 V). There are no joint or
rate limits in the plant, so there are none here. "Stop there" means zero joint rates at T;
the arm is then held by the constant holding command (:meth:`ArmModel.holding_command`).

Transcription: direct collocation with Radau IIA points of degree 3 (the L-stable family of
the plant's own ``radau5`` stepper; the reduced model still has mechanical time constants
near 1 ms), piecewise-constant controls per mesh interval, and a mesh that is the same
fraction of T for every problem: geometrically refined towards both ends (where the
bang-bang controls switch to brake and where the motion starts), coarse in the middle.
IPOPT solves the NLP; ``bound_relax_factor = 0`` keeps u inside [-u_max, u_max], where the
model's saturation has its kink. The result's T_min depends on the mesh by about 0.5 ms
(0.1 %); the controls replayed open loop through the full plant stop within 0.01 deg of the
target (``tests/test_physical_limit.py``).

Examples
--------
>>> from nnpid_cosim.analysis.physical_limit import speed_limit_bound
>>> from nnpid_cosim.plants import ArmParameters, Q0_HANGING, Q_REF
>>> round(speed_limit_bound(Q0_HANGING, Q_REF, ArmParameters()), 4)   # 60 deg at 3.16 rad/s
0.3314
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from nnpid_cosim.constants import STEP
from nnpid_cosim.errors import NnpidCosimError
from nnpid_cosim.plants import N_JOINTS, Q0_HANGING, Q_REF, ArmParameters
from nnpid_cosim.plants.arm import shared_model

__all__ = [
    "MinimumTimeResult",
    "MinimumTimeError",
    "minimum_time",
    "speed_limit_bound",
    "scenario_minimum_times",
    "SCENARIO_CONDITIONS",
    "MODEL_STATEMENT",
]

#: What the optimal control problem is solved on (for reports and run.json).
MODEL_STATEMENT = (
    "quasi-static reduced plant model (ArmModel.rhs_quasi_static: i = (V_a - k N qd)/R), "
    "tau_d = 0, |u| <= command_limit, rest to rest; Radau IIA collocation (degree 3), IPOPT"
)

#: Scenario -> (payload in kg, start of the disturbance in s or None). Sensor noise does not
#: change the plant, and the disturbance scenario's pulse (t = 2 s) comes after the move.
SCENARIO_CONDITIONS: dict[str, tuple[float, float | None]] = {
    "no-load": (0.0, None),
    "disturbance": (0.0, 2.0),
    "max-load": (2.0, None),
    "sensor-noise": (0.0, None),
}

_N_X = 2 * N_JOINTS


class MinimumTimeError(NnpidCosimError, RuntimeError):
    """IPOPT did not solve the minimum-time problem (the message gives its status)."""


@dataclass(frozen=True)
class MinimumTimeResult:
    """The solution of the minimum-time problem.

    Attributes
    ----------
    t_min : float
        Minimum move time T_min (s).
    q0, q_ref : numpy.ndarray, shape (4,)
        Start and target poses (rad).
    payload : float
        Payload mass (kg).
    t_mesh : numpy.ndarray, shape (N + 1,)
        Mesh points (s), from 0 to ``t_min``.
    u : numpy.ndarray, shape (N, 4)
        Optimal drive command on each mesh interval (V), piecewise constant.
    x : numpy.ndarray, shape (N + 1, 8)
        Predicted state [q (rad), qd (rad/s)] at the mesh points.
    u_hold : numpy.ndarray, shape (4,)
        Command (V) that holds the arm at rest at ``q_ref`` after ``t_min``.
    status : str
        IPOPT's return status.
    iterations : int
        IPOPT iterations.
    solve_time : float
        Wall time of the call (s). The NLP and its solver are built once per process and
        settings (a few seconds) and reused with new data (about 1 s per solve).
    model : str
        The model and transcription used (:data:`MODEL_STATEMENT`).
    """

    t_min: float
    q0: np.ndarray
    q_ref: np.ndarray
    payload: float
    t_mesh: np.ndarray
    u: np.ndarray
    x: np.ndarray
    u_hold: np.ndarray
    status: str
    iterations: int
    solve_time: float
    model: str = field(default=MODEL_STATEMENT)

    def control(self, t: ArrayLike) -> np.ndarray:
        """The optimal command at times ``t`` (s), shape ``(len(t), 4)`` (V).

        Piecewise constant on the mesh intervals (left-closed), ``u_hold`` from ``t_min`` on,
        the first interval's value before 0.
        """
        t_arr = np.atleast_1d(np.asarray(t, dtype=float))
        idx = np.searchsorted(self.t_mesh, t_arr, side="right") - 1
        idx = np.clip(idx, 0, self.u.shape[0] - 1)
        out = self.u[idx].copy()
        out[t_arr >= self.t_min] = self.u_hold
        return out

    def sampled_controls(self, h: float = STEP, duration: float | None = None) -> np.ndarray:
        """The command resampled to a zero-order hold of step ``h`` (s), shape (K, 4) (V).

        Sample k is the mean of the optimal piecewise-constant command over
        ``[k h, (k + 1) h)`` (``u_hold`` after ``t_min``), which keeps the voltage's time
        integral over every step. K = ceil(duration / h), default duration ``t_min``.
        """
        if not (math.isfinite(h) and h > 0.0):
            raise ValueError(f"h must be a positive step (s), got {h}")
        duration = self.t_min if duration is None else float(duration)
        n_steps = max(1, math.ceil(duration / h - 1e-9))
        edges = np.concatenate([self.t_mesh[:-1], [self.t_min, math.inf]])
        values = np.vstack([self.u, self.u_hold])
        out = np.zeros((n_steps, N_JOINTS))
        for k in range(n_steps):
            a, b = k * h, (k + 1) * h
            overlap = np.clip(np.minimum(b, edges[1:]) - np.maximum(a, edges[:-1]), 0.0, None)
            out[k] = overlap @ values / h
        return out


def _check_pose(name: str, q: ArrayLike) -> np.ndarray:
    arr = np.asarray(q, dtype=float).reshape(-1)
    if arr.shape != (N_JOINTS,):
        raise ValueError(f"{name} must have {N_JOINTS} joint angles (rad), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr


def speed_limit_bound(q0: ArrayLike, q_ref: ArrayLike, params: ArmParameters) -> float:
    """A simple lower bound of T_min (s): the slowest joint at its no-load speed throughout.

    ``max_j |q_ref,j - q0,j| / (w0 / N)`` with w0 the motor's no-load speed at full supply
    voltage (rad/s) and N the gear ratio: instant acceleration to the speed the motor reaches
    without load, and instant stop. Beyond that speed the motor torque opposes the motion, so
    only gravity or the other links could drive a joint faster (they do not for the benchmark
    move, in which joints 2-4 lift their links; a gear efficiency below 1 only lowers the
    speed the joint reaches); this is a sanity bound, not a proof.
    """
    q0_arr, qr_arr = _check_pose("q0", q0), _check_pose("q_ref", q_ref)
    w_max = params.no_load_speed / params.gear_ratio
    return float(np.max(np.abs(qr_arr - q0_arr)) / w_max)


def _mesh_fractions(first: float, ratio: float, middle: float) -> np.ndarray:
    """Interval lengths as fractions of T: geometric growth from both ends to ``middle``."""
    ramp = []
    width = first
    while width < middle:
        ramp.append(width)
        width *= ratio
    rest = 1.0 - 2.0 * sum(ramp)
    n_mid = max(1, round(rest / middle))
    fractions = np.array(ramp + [rest / n_mid] * n_mid + ramp[::-1])
    return fractions / fractions.sum()


def _collocation_matrix(degree: int) -> np.ndarray:
    """C[r, j] = derivative of the r-th Lagrange basis polynomial at Radau point j."""
    nodes = np.append(0.0, ca.collocation_points(degree, "radau"))
    c = np.zeros((degree + 1, degree + 1))
    for r in range(degree + 1):
        basis = np.poly1d([1.0])
        for s in range(degree + 1):
            if s != r:
                basis *= np.poly1d([1.0, -nodes[s]]) / (nodes[r] - nodes[s])
        derivative = np.polyder(basis)
        for j in range(degree + 1):
            c[r, j] = derivative(nodes[j])
    return c


def _interval_residual(degree: int) -> ca.Function:
    """Collocation equations of one interval (x0, xc, u, h, p) -> residual (8 * degree)."""
    model = shared_model()
    c = _collocation_matrix(degree)
    x0 = ca.SX.sym("x0", _N_X)
    xc = ca.SX.sym("xc", _N_X, degree)
    u = ca.SX.sym("u", N_JOINTS)
    h = ca.SX.sym("h")
    p = ca.SX.sym("p", len(ArmParameters().to_vector()))
    points = ca.horzcat(x0, xc)
    residuals = []
    for j in range(1, degree + 1):
        slope = sum(c[r, j] * points[:, r] for r in range(degree + 1))
        xdot = model.rhs_quasi_static(points[:, j], u, ca.DM.zeros(N_JOINTS), p)
        residuals.append(h * xdot - slope)
    return ca.Function("radau_interval", [x0, xc, u, h, p], [ca.vec(ca.horzcat(*residuals))])


@dataclass(frozen=True)
class _Problem:
    """The transcribed NLP for one (degree, mesh), with the problem data as parameters."""

    opti: ca.Opti
    x: ca.MX
    xc: ca.MX
    u: ca.MX
    t_final: ca.MX
    p: ca.MX
    x_start: ca.MX
    x_end: ca.MX
    u_max: ca.MX
    t_bound: ca.MX
    fractions: np.ndarray


@lru_cache(maxsize=4)
def _problem(degree: int, mesh: tuple[float, ...], max_iter: int) -> _Problem:
    """Build (once per process and settings) the collocation NLP and its IPOPT solver."""
    fractions = _mesh_fractions(*mesh)
    n = fractions.size
    opti = ca.Opti()
    x = opti.variable(_N_X, n + 1)
    xc = opti.variable(_N_X, degree * n)
    u = opti.variable(N_JOINTS, n)
    t_final = opti.variable()
    p = opti.parameter(len(ArmParameters().to_vector()))
    x_start, x_end = opti.parameter(_N_X), opti.parameter(_N_X)
    u_max, t_bound = opti.parameter(), opti.parameter()
    residual = _interval_residual(degree).map(n)(
        x[:, :n], xc, u, t_final * ca.DM(fractions).T, ca.repmat(p, 1, n)
    )
    opti.subject_to(ca.vec(residual) == 0)
    opti.subject_to(x[:, 1:] == xc[:, degree - 1 :: degree])  # Radau: last point = end
    opti.subject_to(x[:, 0] == x_start)
    opti.subject_to(x[:, n] == x_end)
    opti.subject_to(opti.bounded(-u_max, u, u_max))
    opti.subject_to(opti.bounded(0.2 * t_bound, t_final, 50.0 * t_bound + 1.0))
    opti.minimize(t_final)
    opti.solver(
        "ipopt",
        {"print_time": False, "expand": True},
        {
            "print_level": 0,
            "sb": "yes",
            "max_iter": max_iter,
            "tol": 1e-9,
            "mu_strategy": "adaptive",
            "bound_relax_factor": 0.0,
        },
    )
    return _Problem(opti, x, xc, u, t_final, p, x_start, x_end, u_max, t_bound, fractions)


def minimum_time(
    q0: ArrayLike = Q0_HANGING,
    q_ref: ArrayLike = Q_REF,
    payload: float | ArmParameters = 0.0,
    *,
    params: ArmParameters | None = None,
    degree: int = 3,
    mesh: tuple[float, float, float] = (0.002, 1.5, 0.04),
    max_iter: int = 500,
) -> MinimumTimeResult:
    """Minimum time T_min (s) to move from rest at ``q0`` to rest at ``q_ref`` with |u| <= 5 V.

    Parameters
    ----------
    q0, q_ref : array_like, shape (4,)
        Start and target poses (rad); default the benchmark's hanging pose and step target.
    payload : float or ArmParameters
        Payload mass at the tip (kg), with the benchmark's other parameters; or the full
        plant parameters (then ``params`` must be omitted).
    params : ArmParameters, optional
        Full plant parameters (default: the benchmark's with ``payload``); ``payload`` is then
        ignored. The command limit is ``params.command_limit`` (V).
    degree : int
        Radau collocation degree per interval (default 3).
    mesh : (float, float, float)
        ``(first, ratio, middle)``: the first and last interval are ``first * T``; widths grow
        by ``ratio`` towards the middle, where they are about ``middle * T``.
        The default gives 36 intervals.
    max_iter : int
        IPOPT iteration limit.

    Returns
    -------
    MinimumTimeResult
        T_min (s), the optimal piecewise-constant command (V) and the predicted states.

    Raises
    ------
    ValueError
        Bad poses, or a target pose that the drive cannot hold against gravity.
    MinimumTimeError
        IPOPT did not converge.
    """
    q0_arr, qr_arr = _check_pose("q0", q0), _check_pose("q_ref", q_ref)
    if isinstance(payload, ArmParameters):
        if params is not None:
            raise ValueError("give the plant parameters once: as payload or as params")
        params = payload
    elif params is None:
        params = ArmParameters(payload=payload)
    if not isinstance(params, ArmParameters):
        raise TypeError(f"params must be an ArmParameters, got {type(params).__name__}")
    if int(degree) != degree or not 1 <= degree <= 9:
        raise ValueError(f"degree must be an integer in 1..9, got {degree}")
    u_max = params.command_limit
    u_hold = shared_model().holding_command(qr_arr, params)
    if np.any(np.abs(u_hold) >= u_max):
        raise ValueError(
            f"the target pose cannot be held with |u| <= {u_max} V (holding command {u_hold} V)"
        )
    started = time.perf_counter()
    if np.max(np.abs(qr_arr - q0_arr)) == 0.0:
        return MinimumTimeResult(
            0.0, q0_arr, qr_arr, params.payload, np.zeros(1), np.zeros((0, N_JOINTS)),
            np.concatenate([q0_arr, np.zeros(N_JOINTS)])[None, :], u_hold, "trivial", 0, 0.0,
        )  # fmt: skip

    problem = _problem(int(degree), tuple(float(v) for v in mesh), int(max_iter))
    opti, x, xc, u, t_final = problem.opti, problem.x, problem.xc, problem.u, problem.t_final
    fractions, n = problem.fractions, problem.fractions.size
    t_bound = speed_limit_bound(q0_arr, qr_arr, params)
    opti.set_value(problem.p, params.to_vector())
    opti.set_value(problem.x_start, np.concatenate([q0_arr, np.zeros(N_JOINTS)]))
    opti.set_value(problem.x_end, np.concatenate([qr_arr, np.zeros(N_JOINTS)]))
    opti.set_value(problem.u_max, u_max)
    opti.set_value(problem.t_bound, t_bound)

    # initial guess: a straight line in joint space at constant rate over 2.5x the bound
    t_guess = 2.5 * t_bound
    s = np.concatenate([[0.0], np.cumsum(fractions)])
    x_guess = np.vstack(
        [
            q0_arr[:, None] + (qr_arr - q0_arr)[:, None] * s,
            np.repeat(((qr_arr - q0_arr) / t_guess)[:, None], n + 1, axis=1),
        ]
    )
    opti.set_initial(t_final, t_guess)
    opti.set_initial(x, x_guess)
    opti.set_initial(xc, np.repeat(x_guess[:, 1:], degree, axis=1))
    opti.set_initial(u, np.zeros((N_JOINTS, n)))
    opti.set_initial(opti.lam_g, 0.0)
    try:
        sol = opti.solve()
    except RuntimeError as exc:
        status = opti.stats().get("return_status", "unknown")
        raise MinimumTimeError(
            f"IPOPT did not solve the minimum-time problem (payload {params.payload} kg): {status}"
        ) from exc
    stats = sol.stats()
    t_min = float(sol.value(t_final))
    return MinimumTimeResult(
        t_min=t_min,
        q0=q0_arr,
        q_ref=qr_arr,
        payload=params.payload,
        t_mesh=t_min * s,
        u=np.asarray(sol.value(u), dtype=float).reshape(N_JOINTS, n).T,
        x=np.asarray(sol.value(x), dtype=float).reshape(_N_X, n + 1).T,
        u_hold=u_hold,
        status=str(stats["return_status"]),
        iterations=int(stats["iter_count"]),
        solve_time=time.perf_counter() - started,
    )


def scenario_minimum_times(
    scenarios: Iterable[str] = tuple(SCENARIO_CONDITIONS),
    *,
    q0: ArrayLike = Q0_HANGING,
    q_ref: ArrayLike = Q_REF,
    conditions: Mapping[str, tuple[float, float | None]] = SCENARIO_CONDITIONS,
) -> dict[str, float]:
    """T_min (s) per scenario; scenarios with the same payload share one solve.

    Parameters
    ----------
    scenarios : iterable of str
        Scenario names, keys of ``conditions``.
    q0, q_ref : array_like, shape (4,)
        Start and target poses (rad).
    conditions : mapping
        Scenario -> (payload in kg, disturbance start in s or None); default
        :data:`SCENARIO_CONDITIONS`.

    Raises
    ------
    ValueError
        An unknown scenario, or a disturbance that would start before the move could end
        (the problem is solved without external torque).
    """
    out: dict[str, float] = {}
    by_payload: dict[float, float] = {}
    for name in scenarios:
        if name not in conditions:
            raise ValueError(f"unknown scenario {name!r}; known: {', '.join(conditions)}")
        payload, disturbance_start = conditions[name]
        if payload not in by_payload:
            by_payload[payload] = minimum_time(q0, q_ref, payload).t_min
        t_min = by_payload[payload]
        if disturbance_start is not None and disturbance_start < t_min:
            raise ValueError(
                f"scenario {name!r}: the disturbance at {disturbance_start} s starts before "
                f"T_min = {t_min:.3f} s; the minimum-time problem does not model it"
            )
        out[name] = t_min
    return out
