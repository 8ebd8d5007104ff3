"""One live FMU instance through fmpy, FMI 2.0 or 3.0, Co-Simulation or Model Exchange.

:class:`FMUInstance` hides the differences between the two versions from the blocks:

- loading and instantiation (``FMU2Slave``, ``FMU2Model``, ``FMU3Slave``, ``FMU3Model``),
  with a logger that keeps the FMU's messages (:attr:`FMUInstance.log`);
- every call goes through one guard: a status of discard, error or fatal becomes an
  :class:`~.errors.FMUError` with the function, the status, the time and the FMU's log;
- typed values: :class:`ValueGroup` holds the value references and a ctypes buffer per FMI
  type (one ``fmi2Get<T>`` / ``fmi3Get<T>`` call per type), and converts to and from the
  float signals of the diagram, exactly for integers (see :mod:`.description`);
- the life-cycle and Model Exchange calls, named as in FMI 3.0 (``update_discrete_states``
  is ``fmi2NewDiscreteStates`` in FMI 2.0).
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import itertools
import weakref
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from fmpy.fmi1 import FMICallException

from .description import FMUPort
from .errors import STATUS_LABELS, FMUError
from .value_group import ValueGroup, fmi_type

__all__ = ["EventInfo", "FMUInstance", "ValueGroup"]

EventInfo = collections.namedtuple(
    "EventInfo",
    "update_needed terminate nominals_changed values_changed next_time_defined next_time",
)
EventInfo.__doc__ = "What ``fmi2NewDiscreteStates`` / ``fmi3UpdateDiscreteStates`` returned."


class _LogTargets:
    """Routes FMI 2.0 log messages to the instance that logged them.

    fmpy formats the FMU's printf-style messages in a native proxy
    (``fmpy.logging.addLoggerProxy``) that forwards every message, of every FMU in the
    process, to one Python logger: the last one registered. That logger is therefore one
    module-level function that lives as long as the process (a per-block logger freed with
    its block would be called by later FMUs and crash the process), and it finds the block
    through the ``componentEnvironment`` token each instance registers. Messages of FMUs
    that are not this module's (fmpy's own default callbacks) go to fmpy's printer.
    """

    def __init__(self) -> None:
        self._targets: weakref.WeakValueDictionary[int, Any] = weakref.WeakValueDictionary()
        self._tokens = itertools.count(1)

    def register(self, target: Any) -> int:
        token = next(self._tokens)
        self._targets[token] = target
        return token

    def __call__(self, env: Any, instance: bytes, status: int, category: bytes, message: bytes):
        target = self._targets.get(env) if env else None
        if target is not None:
            target._append(status, category, message)
            return
        from fmpy.fmi2 import printLogMessage

        printLogMessage(env, instance, status, category, message)


_LOG_TARGETS = _LogTargets()
_FMI2_LOGGER: list[Any] = []  # the one ctypes callback object, created on first use


def _fmi2_logger() -> Any:
    if not _FMI2_LOGGER:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        _FMI2_LOGGER.append(fmi2CallbackLoggerTYPE(_LOG_TARGETS))
    return _FMI2_LOGGER[0]


class FMUInstance:
    """A loaded and instantiated FMU binary (see the module docstring).

    Parameters
    ----------
    fmi_major : {2, 3}
    interface : {"co-simulation", "model-exchange"}
    model_description : fmpy ModelDescription
    unzip_directory : Path
        The extracted FMU.
    model_identifier, instance_name : str
    logging_on : bool
        ``loggingOn`` of the instantiate call.
    log : deque of str
        Where the FMU's messages go (``"[status] category: text"``).
    """

    def __init__(
        self,
        *,
        fmi_major: int,
        interface: str,
        model_description: Any,
        unzip_directory: Path,
        model_identifier: str,
        instance_name: str,
        logging_on: bool,
        log: collections.deque,
    ) -> None:
        self.fmi_major = fmi_major
        self.interface = interface
        self.model_description = model_description
        self.unzip_directory = unzip_directory
        self.model_identifier = model_identifier
        self.instance_name = instance_name
        self.logging_on = logging_on
        self.log = log
        self.fmu: Any = None
        self.healthy = False
        self._keep: list[Any] = []  # callbacks kept from the garbage collector

    # -- errors ---------------------------------------------------------------------------

    def error(self, exc: BaseException, function: str, t: float) -> FMUError:
        """An FMUError for a failed call, with the FMU's last log messages."""
        status = getattr(exc, "status", None)
        label = f" with status {status} ({STATUS_LABELS[status]})" if status in range(6) else ""
        logged = list(self.log)[-10:]
        if logged:
            said = "; the FMU logged: " + " | ".join(logged)
        elif not self.logging_on:
            said = "; the FMU logged nothing (try FMUBlock(..., logging_on=True))"
        else:
            said = "; the FMU logged nothing"
        detail = "" if status is not None else f" ({type(exc).__name__}: {exc})"
        return FMUError(
            f"FMU {self.model_identifier!r} (instance {self.instance_name!r}): {function} "
            f"failed{label}{detail} at t = {t:.9g} s{said}",
            function=function,
            status=status,
            time=t,
            log=logged,
        )

    @contextlib.contextmanager
    def guard(self, function: str, t: float) -> Iterator[None]:
        """Turn a failed FMI call inside the block into an FMUError (instance unhealthy)."""
        try:
            yield
        except FMICallException as exc:
            self.healthy = False
            raise self.error(exc, function, t) from exc

    def call(self, function: str, t: float, *args: Any) -> Any:
        """Call the FMI function ``function`` with the instance and ``args``."""
        try:
            return getattr(self.fmu, function)(self.fmu.component, *args)
        except FMICallException as exc:
            self.healthy = False
            raise self.error(exc, function, t) from exc

    # -- loading --------------------------------------------------------------------------

    def _logger3(self, env: Any, status: int, category: bytes, message: bytes) -> None:
        self._append(status, category, message)

    def _append(self, status: int, category: bytes | None, message: bytes | None) -> None:
        label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)
        text = (message or b"").decode("utf-8", "replace")
        cat = (category or b"").decode("utf-8", "replace")
        self.log.append(f"[{label}] {cat}: {text}" if cat else f"[{label}] {text}")

    def _fmi2_callbacks(self) -> Any:
        import fmpy
        from fmpy.fmi1 import fmi1CallbackAllocateMemoryTYPE, fmi1CallbackFreeMemoryTYPE
        from fmpy.fmi2 import fmi2CallbackFunctions

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _fmi2_logger()
        callbacks.componentEnvironment = _LOG_TARGETS.register(self)
        callbacks.allocateMemory = fmi1CallbackAllocateMemoryTYPE(fmpy.calloc)
        callbacks.freeMemory = fmi1CallbackFreeMemoryTYPE(fmpy.free)
        try:  # format the FMU's printf-style messages natively (fmpy's proxy)
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(callbacks))
        except Exception:  # noqa: BLE001 - unformatted messages are still useful
            pass
        return callbacks

    def open(self, t0: float) -> None:
        """Load the binary and instantiate it (FMUError naming the cause if it fails)."""
        from fmpy import fmi2, fmi3

        classes = {
            (2, "co-simulation"): fmi2.FMU2Slave,
            (2, "model-exchange"): fmi2.FMU2Model,
            (3, "co-simulation"): fmi3.FMU3Slave,
            (3, "model-exchange"): fmi3.FMU3Model,
        }
        cls = classes[(self.fmi_major, self.interface)]
        md = self.model_description
        token = md.guid if self.fmi_major == 2 else md.instantiationToken
        try:
            self.fmu = cls(
                guid=token,
                unzipDirectory=str(self.unzip_directory),
                modelIdentifier=self.model_identifier,
                instanceName=self.instance_name,
            )
        except Exception as exc:
            raise FMUError(
                f"FMU {self.model_identifier!r}: cannot load its binary: {exc}", time=t0
            ) from exc
        function = (
            "fmi2Instantiate"
            if self.fmi_major == 2
            else (
                "fmi3InstantiateCoSimulation"
                if self.interface == "co-simulation"
                else "fmi3InstantiateModelExchange"
            )
        )
        try:
            if self.fmi_major == 2:
                callbacks = self._fmi2_callbacks()
                self._keep = [callbacks]
                self.fmu.instantiate(callbacks=callbacks, loggingOn=self.logging_on)
            else:
                self.fmu.instantiate(loggingOn=self.logging_on, logMessage=self._logger3)
        except Exception as exc:
            self.close()
            raise self.error(exc, function, t0) from exc
        self.healthy = True

    # -- values ---------------------------------------------------------------------------

    def groups(self, ports: list[FMUPort]) -> list[ValueGroup]:
        """One :class:`ValueGroup` per FMI type of ``ports`` (in first-seen order)."""
        by_type: dict[str, list[FMUPort]] = {}
        for p in ports:
            by_type.setdefault(p.type, []).append(p)
        return [ValueGroup(t, ps, self.fmi_major) for t, ps in by_type.items()]

    def read(self, groups: list[ValueGroup], t: float) -> dict[str, np.ndarray]:
        """Get every group's values and return them as float arrays by port."""
        out: dict[str, np.ndarray] = {}
        for g in groups:
            self.call(g.get_function, t, *g.args())
            out.update(g.to_signals(self.model_identifier))
        return out

    def stage(self, groups: list[ValueGroup], inputs: Mapping[str, np.ndarray]) -> bool:
        """Check and convert the inputs into the buffers; return whether any value changed."""
        changed = False
        for g in groups:
            changed |= g.from_signals(inputs, self.model_identifier, track=True)
        return changed

    def flush(self, groups: list[ValueGroup], t: float) -> None:
        """Set the buffered values, one ``Set`` call per FMI type."""
        for g in groups:
            self.call(g.set_function, t, *g.args())

    def write(self, groups: list[ValueGroup], inputs: Mapping[str, np.ndarray], t: float) -> None:
        """Check the inputs, convert them and set them, one call per FMI type."""
        for g in groups:
            g.from_signals(inputs, self.model_identifier)
            self.call(g.set_function, t, *g.args())

    def set_value(self, variable: Any, value: Any, t: float) -> None:
        """Set one variable (a parameter or start value; an array takes a sequence)."""
        suffix, ctype = fmi_type(self.fmi_major, variable.type)
        values = list(np.ravel(value)) if np.ndim(value) else [value]
        if variable.type == "String":
            values = [str(x).encode() for x in values]
        elif ctype in (ctypes.c_double, ctypes.c_float):
            values = [float(x) for x in values]
        elif ctype in (ctypes.c_bool,):
            values = [bool(x) for x in values]
        else:
            values = [int(x) for x in values]
        vr = (ctypes.c_uint * 1)(variable.valueReference)
        buffer = (ctype * len(values))(*values)
        args = (vr, 1, buffer) if self.fmi_major == 2 else (vr, 1, buffer, len(values))
        self.call(f"fmi{self.fmi_major}Set{suffix}", t, *args)

    # -- life cycle -----------------------------------------------------------------------

    def enter_configuration_mode(self, t: float) -> None:
        """FMI 3.0 only: the mode in which structural parameters are set."""
        self.call("fmi3EnterConfigurationMode", t)

    def exit_configuration_mode(self, t: float) -> None:
        self.call("fmi3ExitConfigurationMode", t)

    def setup_experiment(self, t0: float, tolerance: float | None) -> None:
        """FMI 2.0: ``fmi2SetupExperiment`` (FMI 3.0 passes these on entering init mode)."""
        if self.fmi_major == 2:
            tol = tolerance
            self.call("fmi2SetupExperiment", t0, int(tol is not None), tol or 0.0, t0, 0, 0.0)

    def enter_initialization_mode(self, t0: float, tolerance: float | None) -> None:
        if self.fmi_major == 2:
            self.call("fmi2EnterInitializationMode", t0)
        else:
            tol = tolerance
            self.call("fmi3EnterInitializationMode", t0, tol is not None, tol or 0.0, t0, False,
                      0.0)  # fmt: skip

    def exit_initialization_mode(self, t: float) -> None:
        self.call(f"fmi{self.fmi_major}ExitInitializationMode", t)

    def do_step(self, t: float, h: float) -> None:
        """One communication step; FMUError if the FMU asks to terminate the simulation."""
        if self.fmi_major == 2:
            self.call("fmi2DoStep", t, t, h, 1)
            return
        with self.guard("fmi3DoStep", t):
            _event, terminate, _early, last = self.fmu.doStep(t, h)
        if terminate:
            self.healthy = False
            raise FMUError(
                f"FMU {self.model_identifier!r}: fmi3DoStep at t = {t:.9g} s asked to terminate "
                f"the simulation (last successful time {last:.9g} s)"
                + ("; the FMU logged: " + " | ".join(list(self.log)[-10:]) if self.log else ""),
                function="fmi3DoStep",
                time=t,
                log=list(self.log)[-10:],
            )

    # -- Model Exchange -------------------------------------------------------------------

    def enter_event_mode(self, t: float) -> None:
        self.call(f"fmi{self.fmi_major}EnterEventMode", t)

    def update_discrete_states(self, t: float) -> EventInfo:
        """One step of the event iteration (``fmi2NewDiscreteStates`` in FMI 2.0)."""
        if self.fmi_major == 2:
            with self.guard("fmi2NewDiscreteStates", t):
                return EventInfo(*self.fmu.newDiscreteStates())
        with self.guard("fmi3UpdateDiscreteStates", t):
            return EventInfo(*self.fmu.updateDiscreteStates())

    def enter_continuous_time_mode(self, t: float) -> None:
        self.call(f"fmi{self.fmi_major}EnterContinuousTimeMode", t)

    def completed_integrator_step(self, t: float) -> tuple[bool, bool]:
        """``(enter_event_mode, terminate_simulation)``."""
        with self.guard(f"fmi{self.fmi_major}CompletedIntegratorStep", t):
            return self.fmu.completedIntegratorStep()

    def set_time(self, t: float) -> None:
        self.call(f"fmi{self.fmi_major}SetTime", t, t)

    def set_states(self, x: Any, n: int, t: float) -> None:
        self.call(f"fmi{self.fmi_major}SetContinuousStates", t, x, n)

    def get_states(self, x: Any, n: int, t: float) -> None:
        self.call(f"fmi{self.fmi_major}GetContinuousStates", t, x, n)

    def get_derivatives(self, dx: Any, n: int, t: float) -> None:
        name = "fmi2GetDerivatives" if self.fmi_major == 2 else "fmi3GetContinuousStateDerivatives"
        self.call(name, t, dx, n)

    def get_event_indicators(self, z: Any, n: int, t: float) -> None:
        self.call(f"fmi{self.fmi_major}GetEventIndicators", t, z, n)

    def get_nominals(self, x: Any, n: int, t: float) -> None:
        self.call(f"fmi{self.fmi_major}GetNominalsOfContinuousStates", t, x, n)

    def counts(self, t: float) -> tuple[int, int]:
        """``(continuous states, event indicators)``: FMI 3.0 asks the instance (arrays
        and structural parameters), FMI 2.0 reads the model description."""
        if self.fmi_major == 2:
            md = self.model_description
            return md.numberOfContinuousStates, md.numberOfEventIndicators
        with self.guard("fmi3GetNumberOfContinuousStates", t):
            nx = self.fmu.getNumberOfContinuousStates()
        with self.guard("fmi3GetNumberOfEventIndicators", t):
            nz = self.fmu.getNumberOfEventIndicators()
        return nx, nz

    # -- the end --------------------------------------------------------------------------

    def close(self) -> None:
        """Terminate (if healthy), free the instance and the library; never raises."""
        fmu, self.fmu = self.fmu, None
        if fmu is None:
            return
        prefix = f"fmi{self.fmi_major}"
        try:
            if fmu.component is not None:
                if self.healthy:
                    try:
                        getattr(fmu, f"{prefix}Terminate")(fmu.component)
                    except Exception:  # noqa: BLE001 - freeing must go on
                        pass
                getattr(fmu, f"{prefix}FreeInstance")(fmu.component)
                fmu.component = None
        finally:
            self.healthy = False
            try:
                fmu.freeLibrary()
            except Exception:  # noqa: BLE001
                pass
