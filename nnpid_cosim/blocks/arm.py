"""The nonlinear 4-joint arm (CasADi model) as a block.

Wraps :class:`nnpid_cosim.plants.ArmPlant`, the fixed-step stiff-safe stepper of the
Lagrangian arm with its DC motors, gears and drive. One plant step per communication step,
with the inputs held (zero-order hold), exactly as the FMU does it. With
``payload_input=True`` the payload is an input too (a payload that changes during the run,
see :class:`~nnpid_cosim.blocks.faults.PayloadChange`): the plant's parameter vector, which
every step call takes, is then built for the payload at the start of each step.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import fields
from typing import TYPE_CHECKING

import numpy as np

from nnpid_cosim.errors import choice_message
from nnpid_cosim.plants import N_JOINTS, N_STATES, Q0_HANGING, ArmParameters, ArmPlant
from nnpid_cosim.plants.arm import shared_model
from nnpid_cosim.plants.checks import newton_message, non_finite_message, payload_message

from .base import Block, BlockError, Port

if TYPE_CHECKING:
    from .symbolic_step import StepFailure, SymbolicStep

__all__ = ["ArmPlantBlock"]


@functools.lru_cache(maxsize=8)
def _step_jacobians(scheme: str, h: float, substeps: int, newton_iterations: int):
    """The CasADi function ``(x, u, tau_d, p) -> (dx+/dx, dx+/du, dx+/dtau_d, dx+/dpayload)``
    of one plant step h (s); built once per setting (building it takes seconds)."""
    import casadi as ca

    from nnpid_cosim.plants.parameters import PARAMETER_NAMES
    from nnpid_cosim.plants.stepping import step_function

    f = step_function(scheme, h, substeps, newton_iterations)
    x, u, tau = ca.MX.sym("x", N_STATES), ca.MX.sym("u", N_JOINTS), ca.MX.sym("t", N_JOINTS)
    p = ca.MX.sym("p", len(PARAMETER_NAMES))
    x_next = f(x, u, tau, p)[0]
    return ca.Function("arm_step_jacobians", [x, u, tau, p], [
        ca.jacobian(x_next, x), ca.jacobian(x_next, u), ca.jacobian(x_next, tau),
        ca.jacobian(x_next, p)[:, PARAMETER_NAMES.index("payload")]])  # fmt: skip


class ArmPlantBlock(Block):
    """The benchmark arm: drive commands and disturbance torques in, joint motion out.

    The drive (PWM H-bridge, ``V_a = (6 V / 5 V) sat(u)``) is part of the plant: connect the
    controller's command directly to ``u``; do not add a :class:`~nnpid_cosim.blocks.Drive`.

    Parameters
    ----------
    payload : float, optional
        Point mass at the tip (kg): 0 without load (default), 2.0 at maximum load.
        Overrides the payload of ``parameters``.
    scheme : {"radau5", "quasi-static"}
        Stepping scheme of the plant (see :mod:`nnpid_cosim.plants.stepping`); "radau5"
        integrates the full electrical model with an L-stable implicit method.
    q0 : sequence of 4 float, optional
        Initial joint angles (rad); default the hanging pose [0, -90, 0, 0] deg. The arm
        starts at rest with zero currents.
    h : float, optional
        Step (s) the plant is built for. Default: the master's communication step, read at
        the first step (one plant is built, and cached, per step size). If given, the master
        must step the block with exactly this ``h``.
    substeps, newton_iterations : int
        Substeps per step and Newton iterations per Radau substep (plant settings).
    backend : {"auto", "compiled", "casadi"}
        How the plant's CasADi step is evaluated (compiled C or the CasADi VM).
    parameters : mapping or ArmParameters, optional
        Other plant parameters (``ArmParameters`` field names, SI units), e.g.
        ``{"gear_ratio": 50.0}``; default the benchmark's.
    payload_input : bool
        Add the input port ``payload`` (kg): the payload of each step is read from it
        (held over the step) instead of being fixed; ``payload`` is then only the value
        before the first step. A value outside the accepted range [0, 50] kg stops the run
        with an error naming it. Default False.

    Ports
    -----
    in ``u`` [4] (V): drive commands (saturated to +-5 V inside the plant);
    ``tau_d`` [4] (N m): external joint torques; with ``payload_input``, ``payload`` [1]
    (kg): the payload at the tip.
    out ``q`` [4] (rad): joint angles; ``qd`` [4] (rad/s): joint rates;
    ``i`` [4] (A): motor currents.
    logged (recorded when asked, ``record=["arm.tau_m"]``): ``tau_m`` [4] (N m): the motor
    torques at the joints, ``eta N k_t i`` (gear efficiency eta, gear ratio N, torque
    constant k_t, current i; the viscous friction of the motor is not included).

    States: ``x`` = [q, qd, i] (12). Maths: ``x_(k+1) = Phi_h(x_k, u_k, tau_d,k; p_k)``, one
    step of the plant's scheme over ``[t_k, t_k + h]`` with the parameter vector ``p_k`` (the
    payload of step k); outputs are read from the state, so the block has no direct
    feedthrough. A payload change keeps the state: q and qd are continuous, the arm's
    inertia and gravity load jump.
    """

    input_ports = {
        "u": Port(N_JOINTS, "V", "drive commands"),
        "tau_d": Port(N_JOINTS, "N m", "external joint torques"),
    }
    output_ports = {
        "q": Port(N_JOINTS, "rad", "joint angles"),
        "qd": Port(N_JOINTS, "rad/s", "joint rates"),
        "i": Port(N_JOINTS, "A", "motor currents"),
    }
    log_ports = {"tau_m": Port(N_JOINTS, "N m", "motor torques at the joints, eta N k_t i")}
    direct_feedthrough = False

    def __init__(
        self,
        payload: float | None = None,
        scheme: str = "radau5",
        q0: Sequence[float] | None = None,
        *,
        h: float | None = None,
        substeps: int = 1,
        newton_iterations: int = 3,
        backend: str = "auto",
        parameters: Mapping[str, float] | ArmParameters | None = None,
        payload_input: bool = False,
    ) -> None:
        if isinstance(parameters, ArmParameters):
            params = parameters
        else:
            given = dict(parameters or {})
            known = [f.name for f in fields(ArmParameters)]
            unknown = [k for k in given if k not in known]
            if unknown:
                raise ValueError(
                    "ArmPlantBlock: " + choice_message("plant parameters", unknown, known)
                )
            params = ArmParameters(**given)
        if payload is not None:
            params = params.replace(payload=float(payload))
        self.params = params
        self.scheme = scheme
        self.substeps = substeps
        self.newton_iterations = newton_iterations
        self.backend = backend
        q0 = Q0_HANGING if q0 is None else np.asarray(q0, dtype=float).reshape(-1)
        if q0.shape != (N_JOINTS,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"ArmPlantBlock q0 must be {N_JOINTS} finite angles (rad), got {q0}")
        self.q0 = np.array(q0, dtype=float)
        self.h = None if h is None else float(h)
        if not isinstance(payload_input, bool):
            raise ValueError(
                f"ArmPlantBlock payload_input must be true or false, got {payload_input!r}"
            )
        self.payload_input = payload_input
        if payload_input:
            self.input_ports = {
                **type(self).input_ports,
                "payload": Port(1, "kg", "payload at the tip"),
            }
        self._payload = self.params.payload  # the payload of the next step (kg)
        self._plants: dict[tuple[float, float], ArmPlant] = {}
        self._stepper: tuple[float, ArmPlant] | None = None  # (h, plant) of the last step
        if self.h is not None:
            self._plants[(self.h, self._payload)] = self._build(self.h)  # fail early
        # the state lives in one array, stepped in place; the outputs are views of it
        self._x = self._initial_state()
        self._views()
        self._torque_factor: float | None = None  # N k_t (N m/A), on first log

    def _build(self, h: float) -> ArmPlant:
        params = self.params
        if self._payload != params.payload:
            params = params.replace(payload=self._payload)
        return ArmPlant(
            params,
            scheme=self.scheme,
            h=h,
            substeps=self.substeps,
            newton_iterations=self.newton_iterations,
            backend=self.backend,
        )

    def _initial_state(self) -> np.ndarray:
        x = np.zeros(N_STATES)
        x[:N_JOINTS] = self.q0
        return x

    def _views(self) -> dict[str, np.ndarray]:
        """The outputs as views of the state (the master copies them into its record)."""
        x = self._x
        self._out = {"q": x[:N_JOINTS], "qd": x[N_JOINTS : 2 * N_JOINTS], "i": x[2 * N_JOINTS :]}
        return self._out

    def plant(self, h: float) -> ArmPlant:
        """The :class:`ArmPlant` that steps this block with step ``h`` (s)."""
        if self.h is not None and not math.isclose(h, self.h, rel_tol=1e-12):
            raise BlockError(
                f"ArmPlantBlock was built for h = {self.h:g} s but is stepped with h = {h:g} s; "
                "leave h=None to use the master's step"
            )
        step = self.h if self.h is not None else h
        key = (step, self._payload)
        plant = self._plants.get(key)
        if plant is None:
            self._plants[key] = plant = self._build(step)
        self._stepper = (h, plant)
        return plant

    @property
    def payload(self) -> float:
        """The payload (kg) of the last step (of the next one before the run)."""
        return self._payload

    @property
    def state(self) -> np.ndarray:
        """The current state [q (rad), qd (rad/s), i (A)] (a copy)."""
        return self._x.copy()

    def initialize(self, t0: float) -> None:
        self._x[:] = self._initial_state()
        self._payload = self.params.payload
        self._stepper = None

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        out = self._out
        if out["q"].base is not self._x:  # a copy of the block (deepcopy, pickle) or of _x
            out = self._views()
        return out

    def get_state(self) -> np.ndarray:
        """The state [q (rad), qd (rad/s), i (A)] (a copy)."""
        return self._x.copy()

    def set_state(self, x: np.ndarray) -> None:
        """Set the state [q (rad), qd (rad/s), i (A)]."""
        self._x[:] = np.array(x, dtype=float).reshape(N_STATES)

    def state_names(self) -> list[str]:
        """``q[1]`` .. ``i[4]``, the names of the state's entries."""
        from nnpid_cosim.plants.arm import STATE_NAMES

        return list(STATE_NAMES)

    def jacobians(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> tuple:
        """``(A, B, C, D, "CasADi Jacobian")`` of one step ``h`` (s) at the current state:
        the exact derivatives of the plant's step map (its scheme, substeps and Newton
        iterations) with respect to x and the inputs ``u``, ``tau_d`` (and ``payload``)."""
        jac = _step_jacobians(self.scheme, self.h or h, self.substeps, self.newton_iterations)
        params = self.params.replace(payload=self._payload)
        A, Bu, Bt, Bp = (np.asarray(M, dtype=float) for M in jac(
            self._x, inputs["u"], inputs["tau_d"], params.to_vector()))  # fmt: skip
        B = np.hstack([Bu, Bt, Bp] if self.payload_input else [Bu, Bt])
        C = np.eye(N_STATES)  # q, qd, i are the state
        return A, B, C, np.zeros((N_STATES, B.shape[1])), "CasADi Jacobian"

    def log(self, t: float) -> dict[str, np.ndarray]:
        """The motor torques at the joints ``eta N k_t i`` (N m) at ``t`` (s)."""
        if self._torque_factor is None:
            k = float(shared_model().motor_constants(self.params.to_vector())[0])
            self._torque_factor = self.params.gear_efficiency * self.params.gear_ratio * k
        return {"tau_m": self._torque_factor * self._x[2 * N_JOINTS :]}

    def step(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> None:
        if self.payload_input:
            self._set_payload(float(inputs["payload"][0]), t)
        stepper = self._stepper  # the plant of the last step, while h and the payload stay
        plant = stepper[1] if stepper is not None and stepper[0] == h else self.plant(h)
        plant.step(self._x, inputs["u"], inputs["tau_d"], out=self._x)

    def _set_payload(self, value: float, t: float) -> None:
        if value == self._payload:
            return
        problem = payload_message(value, t)
        if problem is not None:
            raise BlockError(problem)
        self._payload = value
        self._stepper = None

    symbolic_methods = ("initialize", "outputs", "step", "plant")

    def symbolic_step(self, h: float, *, inline: bool = False) -> SymbolicStep:
        """The accelerated form: the plant's substeps (its own compiled library, or its
        CasADi function with ``inline=True``, :mod:`~nnpid_cosim.blocks.compiled_calls`)
        with the parameters and the substep length as ``p``; the Newton residuals are the
        monitor, which :attr:`SymbolicStep.check` turns into the error :meth:`step` would
        have raised (the messages of :mod:`nnpid_cosim.plants.checks`)."""
        import casadi as ca

        from nnpid_cosim.plants.parameters import PARAMETER_NAMES

        from .compiled_calls import arm_substep_call
        from .symbolic_step import SymbolicStep

        step = self.h if self.h is not None else h
        if self.h is not None and not math.isclose(h, self.h, rel_tol=1e-12):
            self.plant(h)  # raises the block's own error for the mismatch
        substeps, newton = int(self.substeps), int(self.newton_iterations)
        call = arm_substep_call(self.scheme, newton, inline)
        sub = call.function
        i_payload = PARAMETER_NAMES.index("payload")
        n_par = len(PARAMETER_NAMES)
        payload_input = bool(self.payload_input)
        params = self.params.replace(payload=self.payload)
        p = np.concatenate([params.to_vector(), [step / substeps]])

        def update(t, x, p, ins, tab):
            par = p[:n_par]
            if payload_input:
                par = ca.vertcat(par[:i_payload], ins["payload"], par[i_payload + 1 :])
            xk, residuals = x, []
            for _ in range(substeps):
                xk, res = sub(xk, ins["u"], ins["tau_d"], par, p[n_par])
                residuals.append(res)
            return xk, ca.vertcat(*residuals)

        def log(t, x, p, ins, tab):
            k = shared_model().motor_constants(p[:n_par])[0]
            gear = (
                p[PARAMETER_NAMES.index("gear_efficiency")] * p[PARAMETER_NAMES.index("gear_ratio")]
            )
            return {"tau_m": gear * k * x[2 * N_JOINTS :]}

        def outputs(t, x, p, ins, tab):
            return {"q": x[:N_JOINTS], "qd": x[N_JOINTS : 2 * N_JOINTS], "i": x[2 * N_JOINTS :]}

        return SymbolicStep(
            ("ArmPlantBlock", self.scheme, substeps, newton, payload_input),
            self.get_state(), p, outputs=outputs, update=update, log=log,
            check=_step_check(step, payload_input), set_state=self.set_state,
            extra={"state_from_outputs": True}, libraries=call.libraries,
        )  # fmt: skip


def _step_check(step: float, payload_input: bool) -> Callable[..., StepFailure | None]:
    """The ``check`` of the arm's symbolic form: the first of its steps that would have
    raised in :meth:`ArmPlantBlock.step` (a payload out of range, a non-finite input, a
    Newton residual above the plant's tolerance), and that error; ``step`` (s) is the
    plant's step."""
    import inspect

    from nnpid_cosim.plants import NewtonConvergenceError, NonFiniteInputError

    tolerance = inspect.signature(ArmPlant).parameters["newton_tolerance"].default

    def check(monitor, inputs, ticks) -> StepFailure | None:
        residual = np.where(np.isnan(monitor), 0.0, monitor)  # max(0.0, nan) is 0.0
        worst = np.maximum(residual.max(axis=1, initial=0.0), 0.0)
        bad = worst > tolerance
        probe = np.hstack([inputs["x"], inputs["u"], inputs["tau_d"]])
        nonfinite = ~np.all(np.isfinite(probe), axis=1)
        failures: list[StepFailure] = []
        if payload_input:
            values, times = inputs["payload"][:, 0], inputs["t"]
            for j in range(len(values)):
                problem = payload_message(float(values[j]), float(times[j]))
                if problem is not None:
                    failures.append((j, BlockError(problem)))
                    break
        if nonfinite.any():
            j = int(np.argmax(nonfinite))
            for name, lo, hi in (("x", 0, 12), ("u", 12, 16), ("tau_d", 16, 20)):
                value = probe[j, lo:hi]
                if not np.all(np.isfinite(value)):
                    failures.append((j, NonFiniteInputError(non_finite_message(name, value))))
                    break
        if bad.any():
            j = int(np.argmax(bad))
            message = newton_message(float(worst[j]), tolerance, step)
            failures.append((j, NewtonConvergenceError(message)))
        return min(failures, key=lambda f: f[0]) if failures else None

    return check
