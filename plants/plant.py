"""The analytical plant as a numeric stepper: state in, state out, one call per step.

:class:`ArmPlant` evaluates the CasADi step function of :mod:`nnpid_cosim.plants.stepping`
(compiled once per scheme and step size) on numpy arrays. It is what the co-simulation
block wraps and what the FMU tests compare against.
"""

from __future__ import annotations

import math
import warnings
from functools import lru_cache

import numpy as np

from nnpid_cosim.constants import STEP
from nnpid_cosim.errors import NnpidCosimError, check_choice

from .arm import N_STATES
from .checks import newton_message, non_finite_message
from .compiled import CompiledFunction, CompilerNotFoundError, cache_dir
from .parameters import N_JOINTS, Q0_HANGING, ArmParameters
from .stepping import check_step_settings, substep_function

__all__ = ["ArmPlant", "NonFiniteInputError", "NewtonConvergenceError", "BACKENDS"]

#: Ways to evaluate the step: "compiled" (C through ctypes, ~10x faster), "casadi" (the
#: CasADi virtual machine, needs no compiler), "auto" (compiled, else casadi with a warning).
BACKENDS = ("auto", "compiled", "casadi")


class NonFiniteInputError(NnpidCosimError, ValueError):
    """An input of the plant step was NaN or infinite."""


class NewtonConvergenceError(NnpidCosimError, RuntimeError):
    """The Radau step's Newton iterations did not converge (the step is too long)."""


@lru_cache(maxsize=8)
def _compiled_substep(scheme: str, newton_iterations: int, directory: str) -> CompiledFunction:
    """One loaded library per scheme and cache folder per process (generating the C to
    find the cached library costs ~0.4 s); every plant clones it for buffers of its own."""
    return CompiledFunction(substep_function(scheme, newton_iterations), directory)


class ArmPlant:
    """Fixed-step analytical plant of the 4-joint arm.

    Parameters
    ----------
    params : ArmParameters, optional
        Plant parameters (default: the benchmark's, no payload).
    scheme : {"radau5", "quasi-static"}
        Stepping scheme (see :mod:`nnpid_cosim.plants.stepping`). Default "radau5".
    h : float
        Communication step (s). Default 1e-3.
    substeps : int
        Substeps per communication step. Default 1.
    newton_iterations : int
        Newton iterations per Radau substep. Default 3.
    newton_tolerance : float
        Largest accepted Newton residual of a Radau substep (rad/s), as in the FMU; a step
        beyond it raises :class:`NewtonConvergenceError` and leaves the caller's state as
        it was. Default 1e-6.
    backend : {"auto", "compiled", "casadi"}
        How the CasADi step is evaluated (see :data:`BACKENDS`); both give the same
        numbers to round-off. Default "auto".

    Notes
    -----
    State ``x`` = [q (4, rad), qd (4, rad/s), i (4, A)]. Inputs: ``u`` (4,) drive command
    (V, saturated to +-command_limit inside the plant), ``tau_d`` (4,) external joint
    torques (N m), both held over the step.

    Examples
    --------
    >>> import numpy as np
    >>> from nnpid_cosim.plants import ArmPlant, Q0_HANGING
    >>> plant = ArmPlant()
    >>> x = plant.initial_state(Q0_HANGING)
    >>> x = plant.step(x, u=np.full(4, 1.0), tau_d=np.zeros(4))
    >>> bool(plant.output(x)["qd"][0] > 0)     # +1 V turns the base the positive way
    True
    """

    def __init__(
        self,
        params: ArmParameters | None = None,
        scheme: str = "radau5",
        h: float = STEP,
        substeps: int = 1,
        newton_iterations: int = 3,
        newton_tolerance: float = 1e-6,
        backend: str = "auto",
    ) -> None:
        self.params = ArmParameters() if params is None else params
        if not isinstance(self.params, ArmParameters):
            raise TypeError(f"params must be an ArmParameters, got {type(params).__name__}")
        self.scheme = scheme
        self.h = float(h)
        self.substeps = int(substeps)
        check_choice("backend", backend, BACKENDS)
        check_step_settings(scheme, h, substeps, newton_iterations)
        # one compiled substep (h is an input) serves every step size and substep count
        function = substep_function(scheme, int(newton_iterations))
        self._h_sub = self.h / self.substeps
        self.backend = "casadi"
        self._step = function
        if backend in ("auto", "compiled"):
            try:
                shared = _compiled_substep(scheme, int(newton_iterations), str(cache_dir()))
                self._step = shared.clone()  # buffers of its own: plants and threads independent
                self.backend = "compiled"
            except CompilerNotFoundError:
                if backend == "compiled":
                    raise
                warnings.warn(
                    "no C compiler found: the plant runs in CasADi's virtual machine (slower)",
                    RuntimeWarning,
                    stacklevel=2,
                )
        self._p = self.params.to_vector()
        if self.backend == "compiled":
            # set once: the parameters and the substep length never change, and only this
            # plant writes its buffers (``_step_generic`` rewrites them with the same values)
            buffers = self._step.inputs
            buffers[3][:] = self._p
            buffers[4][0] = self._h_sub
            self._buffers = buffers[:3]
            # x, u, tau_d are the first 20 entries of one block: one dot product with ones
            # detects any NaN or Inf among them (they propagate), and only then look closer
            self._finite_probe = self._step.input_block[: N_STATES + 2 * N_JOINTS]
            self._ones = np.ones(N_STATES + 2 * N_JOINTS)
        self.last_residual = 0.0
        if not (np.isfinite(newton_tolerance) and newton_tolerance > 0):
            raise ValueError(f"newton_tolerance must be > 0 rad/s, got {newton_tolerance!r}")
        self.newton_tolerance = float(newton_tolerance)

    def initial_state(self, q0: np.ndarray | None = None) -> np.ndarray:
        """State at rest at pose ``q0`` (rad; default the hanging pose) with zero current."""
        q0 = Q0_HANGING if q0 is None else np.asarray(q0, dtype=float).reshape(-1)
        if q0.shape != (N_JOINTS,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"q0 must be 4 finite joint angles (rad), got {q0!r}")
        x = np.zeros(N_STATES)
        x[:N_JOINTS] = q0
        return x

    def step(
        self,
        x: np.ndarray,
        u: np.ndarray,
        tau_d: np.ndarray | None = None,
        *,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """Advance the state by one communication step h with u and tau_d held.

        Parameters
        ----------
        x : ndarray (12,)
            State [q (rad), qd (rad/s), i (A)] at the start of the step.
        u : ndarray (4,)
            Drive commands (V), held over the step.
        tau_d : ndarray (4,), optional
            External joint torques (N m), held over the step; default zero.
        out : ndarray (12,), optional
            Where to write the new state (it may be ``x`` itself: an in-place step); by
            default a new array. On an error it is left as it was.

        Returns
        -------
        ndarray (12,)
            The state at the end of the step (``out`` when given).

        Raises
        ------
        NonFiniteInputError
            If the state or an input contains NaN or Inf.
        """
        if self.backend == "compiled":
            x_next, worst = self._step_compiled(x, u, tau_d)
        else:
            x_next, worst = self._step_generic(x, u, tau_d)
        self.last_residual = worst
        if not worst <= self.newton_tolerance:
            raise NewtonConvergenceError(newton_message(worst, self.newton_tolerance, self.h))
        if out is None:
            return x_next.copy()
        out[:] = x_next
        return out

    def _step_compiled(
        self, x: np.ndarray, u: np.ndarray, tau_d: np.ndarray | None
    ) -> tuple[np.ndarray, float]:
        """The hot path: inputs copied straight into the C function's buffers (the parameters
        and the substep length are in them already); returns the C output buffer (the next
        call overwrites it) and the largest Newton residual (rad/s)."""
        buf_x, buf_u, buf_tau = self._buffers
        try:
            buf_x[:] = x
            buf_u[:] = u
            if tau_d is None:
                buf_tau[:] = 0.0
            else:
                buf_tau[:] = tau_d
        except (ValueError, TypeError):
            return self._step_generic(x, u, tau_d)  # reports the bad shape
        if not math.isfinite(self._finite_probe.dot(self._ones)):
            return self._step_generic(x, u, tau_d)
        evaluate = self._step.evaluate
        x_out, residual = evaluate()
        worst = max(0.0, residual[0])  # as below: a NaN residual does not count as the worst
        if self.substeps > 1:
            for _ in range(self.substeps - 1):
                buf_x[:] = x_out
                x_out, residual = evaluate()
                worst = max(worst, residual[0])
        return x_out, float(worst)

    def _step_generic(
        self, x: np.ndarray, u: np.ndarray, tau_d: np.ndarray | None
    ) -> tuple[np.ndarray, float]:
        u = np.asarray(u, dtype=float).reshape(-1)
        tau = np.zeros(N_JOINTS) if tau_d is None else np.asarray(tau_d, float).reshape(-1)
        for name, value, width in (
            ("x", x, N_STATES),
            ("u", u, N_JOINTS),
            ("tau_d", tau, N_JOINTS),
        ):
            value = np.asarray(value, dtype=float)
            if value.size != width:
                raise ValueError(f"plant input {name} must have {width} entries, got {value.size}")
            if not np.all(np.isfinite(value)):
                raise NonFiniteInputError(non_finite_message(name, value))
        worst = 0.0
        x_next = np.asarray(x, dtype=float).reshape(-1)
        for _ in range(self.substeps):
            x_next, residual = self._step(x_next, u, tau, self._p, self._h_sub)
            x_next = np.array(x_next, dtype=float).reshape(-1)
            worst = max(worst, float(np.asarray(residual).reshape(-1)[0]))
        return x_next, worst

    @staticmethod
    def output(x: np.ndarray) -> dict[str, np.ndarray]:
        """Split a state into ``q`` (rad), ``qd`` (rad/s) and ``i`` (A)."""
        x = np.asarray(x, dtype=float).reshape(-1)
        return {
            "q": x[:N_JOINTS].copy(),
            "qd": x[N_JOINTS : 2 * N_JOINTS].copy(),
            "i": x[2 * N_JOINTS :].copy(),
        }
