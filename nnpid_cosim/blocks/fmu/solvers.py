"""Stiff-capable integrators for a Model Exchange FMU, with root finding on event indicators.

Both integrators work on an :class:`~.instance.FMUInstance` in Continuous-Time Mode and offer
the same two calls:

- ``reset(t)``: restart from the FMU's current continuous states (after an event, or when
  the held inputs change at a communication point);
- ``advance(t_stop) -> (t, root_found)``: integrate towards ``t_stop``, stopping exactly at
  ``t_stop`` (the integrator never evaluates the model past it) or earlier at the first
  sign change of an event indicator (located by root finding). On return the FMU's time
  and continuous states are those of the returned ``t``.

:class:`CVodeIntegrator` is SUNDIALS CVODE (variable-order BDF, Newton iteration with a
dense difference-quotient Jacobian) through the libraries fmpy bundles (``fmpy.sundials``),
with the stop time set at every call. :class:`ScipyIntegrator` is
:func:`scipy.integrate.solve_ivp` with ``BDF`` or ``Radau`` and terminal events. Tolerances:
relative ``rtol``, absolute ``rtol * nominal`` per state (the FMU's nominal values).

An FMU call that fails inside a right-hand side stops the integrator and is raised as the
FMU's own :class:`~.errors.FMUError`; a solver failure is an FMUError naming the solver,
the time and its message.
"""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np

from .errors import FMUError
from .instance import FMUInstance

__all__ = ["SOLVERS", "CVodeIntegrator", "ScipyIntegrator", "make_integrator"]

#: Accepted ``solver`` names.
SOLVERS = ("cvode", "bdf", "radau")


class CVodeIntegrator:
    """SUNDIALS CVODE (BDF) through ``fmpy.sundials`` (see the module docstring)."""

    def __init__(self, fmu: FMUInstance, nx: int, nz: int, t0: float, rtol: float) -> None:
        from fmpy import sundials as sd
        from fmpy.sundials.libraries import sundials_cvode

        self._sd = sd
        self.fmu = fmu
        self.n_states = nx
        self.nx = max(nx, 1)  # a model without states integrates a dummy x' = 0
        self.nz = nz
        self.rtol = rtol
        self.t = t0
        self._failure: BaseException | None = None
        self._solver_error: tuple | None = None
        self.sunctx = sd.SUNContext()
        self._check(sd.SUNContext_Create(sd.SUN_COMM_NULL, ctypes.byref(self.sunctx)), "create")
        self.x = sd.N_VNew_Serial(self.nx, self.sunctx)
        self.abstol = sd.N_VNew_Serial(self.nx, self.sunctx)
        self.px = sd.NV_DATA_S(self.x)
        self.np_x = np.ctypeslib.as_array(self.px, (self.nx,))
        self.np_abstol = np.ctypeslib.as_array(sd.NV_DATA_S(self.abstol), (self.nx,))
        self._load_states(t0)
        self.mem = sd.CVodeCreate(sd.CV_BDF, self.sunctx)
        self._f = sd.CVRhsFn(self._rhs)
        self._g = sd.CVRootFn(self._roots)
        self._eh = sd.SUNErrHandlerFn(self._error_handler)
        self._check(sd.CVodeInit(self.mem, self._f, t0, self.x), "CVodeInit")
        self._check(sd.CVodeSVtolerances(self.mem, rtol, self.abstol), "CVodeSVtolerances")
        self._check(sd.CVodeRootInit(self.mem, nz, self._g), "CVodeRootInit")
        self.A = sd.SUNDenseMatrix(self.nx, self.nx, self.sunctx)
        self.LS = sd.SUNLinSol_Dense(self.x, self.A, self.sunctx)
        self._check(sd.CVodeSetLinearSolver(self.mem, self.LS, self.A), "CVodeSetLinearSolver")
        self._check(sd.CVodeSetMaxNumSteps(self.mem, 100_000), "CVodeSetMaxNumSteps")
        self._check(sd.CVodeSetNoInactiveRootWarn(self.mem), "CVodeSetNoInactiveRootWarn")
        try:  # SUNDIALS' default handler prints to stderr: the message goes into FMUError
            from fmpy.sundials.libraries import sundials_core

            clear = sundials_core.SUNContext_ClearErrHandlers
            clear.argtypes, clear.restype = [sd.SUNContext], ctypes.c_int
            clear(self.sunctx)
        except AttributeError:  # pragma: no cover - an older SUNDIALS
            pass
        self._check(sd.SUNContext_PushErrHandler(self.sunctx, self._eh, None), "errors")
        self._set_stop = sundials_cvode.CVodeSetStopTime
        self._set_stop.argtypes = [ctypes.c_void_p, sd.sunrealtype]
        self._set_stop.restype = ctypes.c_int

    def _check(self, flag: int, what: str) -> None:
        if flag != 0:
            raise FMUError(f"FMU {self.fmu.model_identifier!r}: CVode setup ({what}) failed")

    def _error_handler(self, line, func, file, msg, code, user_data, sunctx) -> None:
        self._solver_error = (code, (func or b"").decode(), (msg or b"").decode())

    def _load_states(self, t: float) -> None:
        if self.n_states:
            self.fmu.get_states(self.px, self.nx, t)
            self.fmu.get_nominals(self.np_abstol.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                                  self.nx, t)  # fmt: skip
            nominal = np.where(self.np_abstol > 0, self.np_abstol, 1.0)
            self.np_abstol[:] = self.rtol * nominal
        else:
            self.np_x[:] = 0.0
            self.np_abstol[:] = self.rtol

    def _rhs(self, t: float, y: Any, ydot: Any, user_data: Any) -> int:
        try:
            self.fmu.set_time(t)
            if self.n_states:
                self.fmu.set_states(self._sd.NV_DATA_S(y), self.nx, t)
                self.fmu.get_derivatives(self._sd.NV_DATA_S(ydot), self.nx, t)
            else:
                np.ctypeslib.as_array(self._sd.NV_DATA_S(ydot), (1,))[:] = 0.0
        except BaseException as exc:  # noqa: BLE001 - raised again after CVode returns
            self._failure = exc
            return -1
        return 0

    def _roots(self, t: float, y: Any, gout: Any, user_data: Any) -> int:
        try:
            self.fmu.set_time(t)
            if self.n_states:
                self.fmu.set_states(self._sd.NV_DATA_S(y), self.nx, t)
            self.fmu.get_event_indicators(gout, self.nz, t)
        except BaseException as exc:  # noqa: BLE001
            self._failure = exc
            return -1
        return 0

    def reset(self, t: float) -> None:
        self._load_states(t)
        self._check(self._sd.CVodeReInit(self.mem, t, self.x), "CVodeReInit")
        self.t = t

    def advance(self, t_stop: float) -> tuple[float, bool]:
        sd = self._sd
        self._check(self._set_stop(self.mem, t_stop), "CVodeSetStopTime")
        tret = sd.realtype(0.0)
        self._failure = None
        flag = sd.CVode(self.mem, t_stop, self.x, ctypes.byref(tret), sd.CV_NORMAL)
        if self._failure is not None:
            raise self._failure
        if flag < 0:
            code, func, msg = self._solver_error or (flag, "CVode", "")
            raise FMUError(
                f"FMU {self.fmu.model_identifier!r}: the Model Exchange solver CVode failed "
                f"between t = {self.t:.9g} s and {t_stop:.9g} s (flag {flag}, {func}: {msg}); "
                "try a looser tolerance, solver='radau', or the Co-Simulation interface",
                function="CVode",
                time=self.t,
            )
        t = tret.value if flag != 1 else t_stop  # CV_TSTOP_RETURN: exactly the stop time
        self.fmu.set_time(t)
        if self.n_states:
            self.fmu.set_states(self.px, self.nx, t)
        self.t = t
        return t, flag == 2  # CV_ROOT_RETURN

    def __del__(self) -> None:
        try:
            self._sd.CVodeFree(ctypes.byref(ctypes.c_void_p(self.mem)))
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


class ScipyIntegrator:
    """:func:`scipy.integrate.solve_ivp` (BDF or Radau) with terminal events."""

    def __init__(
        self, fmu: FMUInstance, nx: int, nz: int, t0: float, rtol: float, method: str
    ) -> None:
        self.fmu = fmu
        self.nx, self.nz = nx, nz
        self.rtol = rtol
        self.method = method
        self._x = (ctypes.c_double * max(nx, 1))()
        self._dx = (ctypes.c_double * max(nx, 1))()
        self._z = (ctypes.c_double * max(nz, 1))()
        self.np_x = np.ctypeslib.as_array(self._x)
        self.np_dx = np.ctypeslib.as_array(self._dx)
        self.np_z = np.ctypeslib.as_array(self._z)
        self.reset(t0)

    def reset(self, t: float) -> None:
        self.t = t
        if self.nx:
            self.fmu.get_states(self._x, self.nx, t)
            nominal = (ctypes.c_double * self.nx)()
            self.fmu.get_nominals(nominal, self.nx, t)
            n = np.ctypeslib.as_array(nominal)
            self.atol = self.rtol * np.where(n > 0, n, 1.0)

    def _set(self, t: float, x: np.ndarray) -> None:
        self.fmu.set_time(t)
        if self.nx:
            self.np_x[:] = x
            self.fmu.set_states(self._x, self.nx, t)

    def _rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        self._set(t, x)
        if not self.nx:
            return np.zeros(1)
        self.fmu.get_derivatives(self._dx, self.nx, t)
        return self.np_dx.copy()

    def _indicator(self, i: int, t: float, x: np.ndarray) -> float:
        self._set(t, x)
        self.fmu.get_event_indicators(self._z, self.nz, t)
        return float(self.np_z[i])

    def _event(self, i: int):
        def indicator(t: float, x: np.ndarray) -> float:
            return self._indicator(i, t, x)

        indicator.terminal = True
        indicator.index = i
        return indicator

    def _past_root(self, sol: Any, i: int, sign: float, t: float, x: np.ndarray, t_stop: float):
        """The point just after the root where indicator ``i`` has left the sign ``sign``.

        The root finder may land on either side of the crossing; the FMU's event update
        must see the indicator changed (as CVODE returns it), so step forward on the dense
        output by 1e-12 s, doubling, up to ``t_stop``.
        """
        if np.sign(self._indicator(i, t, x)) != sign:
            return t, x
        delta = 1e-12 * max(1.0, abs(t))
        while t + delta < t_stop:
            x_after = sol.sol(t + delta)
            if np.sign(self._indicator(i, t + delta, x_after)) != sign:
                return t + delta, x_after
            delta *= 2
        return t_stop, sol.sol(t_stop)

    def advance(self, t_stop: float) -> tuple[float, bool]:
        from scipy.integrate import solve_ivp

        x0 = self.np_x[: self.nx].copy() if self.nx else np.zeros(1)
        watched, signs = [], {}
        if self.nz:  # an indicator that starts at zero (just after its event) is not watched
            self._set(self.t, x0)
            self.fmu.get_event_indicators(self._z, self.nz, self.t)
            for i in range(self.nz):
                if self.np_z[i] != 0.0:
                    watched.append(self._event(i))
                    signs[i] = float(np.sign(self.np_z[i]))
        sol = solve_ivp(
            self._rhs, (self.t, t_stop), x0, method=self.method, rtol=self.rtol,
            atol=self.atol if self.nx else self.rtol, events=watched or None,
            dense_output=bool(watched),
        )  # fmt: skip
        if sol.status == -1:
            raise FMUError(
                f"FMU {self.fmu.model_identifier!r}: the Model Exchange solver "
                f"{self.method} failed between t = {self.t:.9g} s and {t_stop:.9g} s: "
                f"{sol.message}",
                function=self.method,
                time=self.t,
            )
        if sol.status == 1:  # an event indicator changed sign: the earliest root
            hits = [(te[0], ye[0], ev.index)
                    for te, ye, ev in zip(sol.t_events, sol.y_events, watched, strict=True)
                    if len(te)]  # fmt: skip
            t, x, i = min(hits, key=lambda hit: hit[0])
            t, x = self._past_root(sol, i, signs[i], float(t), x, t_stop)
        else:
            t, x = t_stop, sol.y[:, -1]
        self._set(float(t), x)
        self.t = float(t)
        return self.t, sol.status == 1


def make_integrator(
    solver: str, fmu: FMUInstance, nx: int, nz: int, t0: float, rtol: float
) -> CVodeIntegrator | ScipyIntegrator:
    """The integrator named ``solver`` (one of :data:`SOLVERS`)."""
    if solver == "cvode":
        try:
            return CVodeIntegrator(fmu, nx, nz, t0, rtol)
        except (ImportError, OSError) as exc:
            raise FMUError(
                f"FMU {fmu.model_identifier!r}: CVode is not available on this platform "
                f"(fmpy.sundials: {exc}); use solver='bdf' or solver='radau' (scipy)"
            ) from exc
    return ScipyIntegrator(fmu, nx, nz, t0, rtol, "BDF" if solver == "bdf" else "Radau")
