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
SX function of the assumed model's parameters, called by the law.

Solver. Single shooting with input blocking (``blocks``, default (1, 1, 2, 3, 4, 4)
decision periods per move: 6 moves, 24 unknowns), Gauss-Newton SQP: at most
``max_iterations`` (default 2) box-constrained QPs :math:`\\min \\|J\\Delta + \\rho\\|^2`,
:math:`|u + \\Delta| \\le u_{max}`, solved by CasADi's ``qrqp``, each from the plan of the
previous decision shifted by one period (warm start; the first decision starts from
:math:`u_{ss}`); an iteration that moves no command by 1e-4 V ends the SQP.

State estimate and offset-free action. :math:`\\hat x = (y, \\hat{\\dot q})`, the measured
angles and the filtered-difference velocity of the other baselines (T_f = 5 ms,
:func:`~nnpid_cosim.controllers.laws.arm_base.velocity_estimate`), updated every sample. The
input disturbance :math:`\\hat d` (V) is updated at every decision from the last prediction:
:math:`\\hat d \\leftarrow \\hat d + \\gamma B^{+}(\\hat x - F(\\hat x_{prev}, u_{prev} +
\\hat d))` with :math:`B = \\partial F/\\partial u` and :math:`\\gamma` =
``disturbance_gain`` (0.3), so a payload the model does not know leaves no steady-state
error.

The law is one CasADi function (:mod:`~nnpid_cosim.controllers.laws.nmpc_law`: the
estimator, the disturbance update and the SQP with ``qrqp`` generated to C together), so the
block runs as every other controller does: compiled (the default) or in CasADi's virtual
machine, in both run modes of a diagram and in ``run_batch``. A decision whose QP fails (a
step that is not finite or misses the QP's optimality conditions) keeps the moves it had and
counts in the diagnostic ``failures``.
"""

from __future__ import annotations

import numpy as np

from nnpid_cosim.plants.parameters import ArmParameters

from .arm_controller import DEFAULT_VELOCITY_FILTER, ArmController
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


class NMPC(ArmController):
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
    blocks : tuple of int
        Decision periods per move (input blocking), adding up to ``horizon``. Default
        (1, 1, 2, 3, 4, 4).
    substeps : int
        Linearly implicit Euler steps per decision period. Default 4.
    disturbance_gain : float
        Gain gamma (1) of the input-disturbance update, >= 0. Default 0.3.
    max_iterations : int
        Gauss-Newton iterations (QPs) per decision at most. Default 2.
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
    backend : {"compiled", "casadi"}
        Who evaluates the law (:mod:`~nnpid_cosim.controllers.arm_controller`).
    """

    #: no controller FMU: its directional derivatives would run through the QP solver
    exports_fmu = False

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
        backend: str = "compiled",
    ) -> None:
        ts = _check(ts, "ts", "s")
        self.decision_period = _check(decision_period, "decision_period", "s")
        ratio = self.decision_period / ts
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"decision_period = {decision_period!r} s must be a whole "
                             f"multiple of ts = {ts!r} s")  # fmt: skip
        self.samples_per_decision = int(round(ratio))
        self.horizon = _check(horizon, "horizon", "decision periods", integer=True)
        self.angle_tolerance = _check(angle_tolerance, "angle_tolerance", "rad")
        self.velocity_tolerance = _check(velocity_tolerance, "velocity_tolerance", "rad/s")
        self.substeps = _check(substeps, "substeps", "implicit Euler steps", integer=True)
        self.max_iterations = _check(max_iterations, "max_iterations", "", integer=True)
        self.disturbance_gain = _check(disturbance_gain, "disturbance_gain", "", minimum=-1e-300)
        blocks = tuple(blocks)
        whole = all(isinstance(b, (int, np.integer)) and not isinstance(b, bool) and b >= 1
                    for b in blocks)  # fmt: skip
        if not blocks or not whole or sum(blocks) != self.horizon:
            raise ValueError(f"blocks must be whole numbers >= 1 of decision periods that add "
                             f"up to horizon = {self.horizon}, got {blocks!r}")  # fmt: skip
        self.blocks = tuple(int(b) for b in blocks)
        u_max = _check(u_max, "u_max", "V")
        velocity_filter = _check(velocity_filter, "velocity_filter", "s", minimum=-1e-300)
        model = ArmParameters() if model is None else model
        if not isinstance(model, ArmParameters):
            raise ValueError(f"model must be an ArmParameters, got {type(model).__name__}")
        self.model = model
        super().__init__(ts=ts, u_max=u_max, velocity_filter=velocity_filter, seed=seed,
                         backend=backend)  # fmt: skip

    def _extra_state(self) -> dict[str, np.ndarray]:
        return {
            "u_held": np.zeros(N_JOINTS), "count": np.zeros(1), "failures": np.zeros(1),
            "d_est": np.zeros(N_JOINTS), "x_pred": np.zeros(_N_X),
            "b_pred": np.zeros(_N_X * N_JOINTS), "plan": np.zeros(N_JOINTS * len(self.blocks)),
        }  # fmt: skip

    def law_spec(self):
        """The CasADi law (:func:`.laws.nmpc_law.nmpc_spec`)."""
        from .laws.nmpc_law import nmpc_spec

        return nmpc_spec(self)
