"""FMUBlock: any FMI 2.0 Co-Simulation FMU as a block, through fmpy's ``FMU2Slave``.

The block follows the FMI 2.0 co-simulation calling sequence:

- ``initialize(t0)``: load the binary, ``fmi2Instantiate``, ``fmi2SetupExperiment(t0)``,
  set the parameters (start values), ``fmi2EnterInitializationMode``,
  ``fmi2ExitInitializationMode``, read the outputs;
- ``outputs(t, inputs)``: the outputs at ``t`` (for an FMU with direct feedthrough the
  inputs are set first with ``fmi2SetReal``);
- ``step(t, h, inputs)``: ``fmi2SetReal`` the inputs, one ``fmi2DoStep(t, h)``, read the
  outputs for ``t + h``;
- ``terminate()``: ``fmi2Terminate`` (when the FMU is still healthy) and
  ``fmi2FreeInstance``; the master calls it also when a run fails.

Ports come from the FMU's Real variables with causality ``input`` and ``output``. Structured
names ``u[1]``, ..., ``u[n]`` (1-based, contiguous) become one port ``u`` of width n; other
names become scalar ports of the same name. Integer, Boolean and String inputs and outputs are
not mapped (they keep their start values; see :attr:`FMUBlock.unmapped`).

A call that returns ``fmi2Discard``, ``fmi2Error`` or ``fmi2Fatal`` raises :class:`FMUError`
with the FMI function, the status, the simulation time and what the FMU logged.

Hostile files are refused at construction with an :class:`FMUError` saying what is wrong,
before anything is extracted: a file that is not a zip archive, an archive without
``modelDescription.xml`` at its root, a malformed ``modelDescription.xml``, an FMI version
other than 2.0, no Co-Simulation interface, no binary for this platform, and archive members
that would land outside the extraction folder (``..`` components, absolute paths, drive
letters, backslashes, symbolic links: fmpy's own extraction refuses absolute paths and drive
letters but lets ``zipfile`` silently rename ``../`` members). Parameter values outside the
``min``/``max`` of the model description are refused too, naming the accepted range.
"""

from __future__ import annotations

import collections
import ctypes
import math
import re
import shutil
import stat
import weakref
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .base import Block, BlockError, Port

__all__ = ["FMUBlock", "FMUError", "FMUPort", "check_fmu_archive"]

_ELEMENT = re.compile(r"^(.+)\[(\d+)\]$")
_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
_MODEL_DESCRIPTION = "modelDescription.xml"


class FMUError(BlockError):
    """An FMI call failed.

    Attributes
    ----------
    function : str
        The FMI function (``"fmi2DoStep"``, ...).
    status : int or None
        Its fmi2Status (2 discard, 3 error, 4 fatal), None for errors outside a call.
    time : float or None
        Simulation time (s) of the call.
    log : list of str
        The FMU's log messages around the failure (oldest first).
    """

    def __init__(
        self,
        message: str,
        *,
        function: str = "",
        status: int | None = None,
        time: float | None = None,
        log: list[str] | None = None,
    ) -> None:
        super().__init__(message)
        self.function = function
        self.status = status
        self.time = time
        self.log = list(log or [])


@dataclass(frozen=True)
class FMUPort:
    """How a block port maps onto FMU variables (value references in element order)."""

    name: str
    variables: tuple[str, ...]
    value_references: tuple[int, ...]
    unit: str
    description: str


def _unit_of(variable: Any) -> str:
    unit = getattr(variable, "unit", None)
    if not unit and getattr(variable, "declaredType", None) is not None:
        unit = getattr(variable.declaredType, "unit", None)
    return unit or "1"


def _group_ports(variables: list[Any]) -> list[FMUPort]:
    """Group structured names ``x[1]..x[n]`` into vector ports; keep the rest scalar."""
    groups: dict[str, dict[int, Any]] = collections.OrderedDict()
    order: list[tuple[str, Any]] = []  # (port name, first variable) in declaration order
    for v in variables:
        m = _ELEMENT.match(v.name)
        if m:
            base, index = m.group(1), int(m.group(2))
            if base not in groups:
                groups[base] = {}
                order.append((base, None))
            groups[base][index] = v
        else:
            order.append((v.name, v))
    ports: list[FMUPort] = []
    for name, scalar in order:
        if scalar is not None:
            ports.append(
                FMUPort(
                    name,
                    (name,),
                    (scalar.valueReference,),
                    _unit_of(scalar),
                    scalar.description or "",
                )
            )
            continue
        elements = groups[name]
        if sorted(elements) == list(range(1, len(elements) + 1)):
            vs = [elements[i] for i in range(1, len(elements) + 1)]
            ports.append(
                FMUPort(
                    name,
                    tuple(v.name for v in vs),
                    tuple(v.valueReference for v in vs),
                    _unit_of(vs[0]),
                    vs[0].description or "",
                )
            )
        else:  # not a clean 1..n vector: one scalar port per element, named as in the FMU
            for i in sorted(elements):
                v = elements[i]
                ports.append(
                    FMUPort(
                        v.name, (v.name,), (v.valueReference,), _unit_of(v), v.description or ""
                    )
                )
    return ports


def _unsafe_member(info: zipfile.ZipInfo) -> str | None:
    """Why an archive member would be written outside the extraction folder, or None."""
    name = info.filename
    if "\\" in name:
        return "it contains a backslash (zip names use forward slashes)"
    if name.startswith("/"):
        return "it is an absolute path"
    if ":" in name:
        return "it names a drive or device (':')"
    if ".." in name.split("/"):
        return "it climbs out of the folder with '..'"
    if stat.S_ISLNK(info.external_attr >> 16):
        return "it is a symbolic link"
    return None


def check_fmu_archive(path: str | Path) -> None:
    """Refuse an FMU file that is not a safe zip archive with ``modelDescription.xml``.

    Reads only the archive's directory (nothing is extracted). Raises :class:`FMUError`
    naming the file and the problem: not a zip archive; a member whose name climbs out of
    the extraction folder (``..``), is absolute, names a drive, has backslashes or is a
    symbolic link; no ``modelDescription.xml`` at the root. A folder (an extracted FMU)
    only needs its ``modelDescription.xml``.
    """
    path = Path(path)
    if path.is_dir():
        if not (path / _MODEL_DESCRIPTION).is_file():
            raise FMUError(
                f"FMUBlock: {path} is a folder without {_MODEL_DESCRIPTION}; give an .fmu file "
                "or the folder of an extracted FMU"
            )
        return
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
    except (zipfile.BadZipFile, OSError) as exc:
        raise FMUError(
            f"FMUBlock: {path.name} is not an FMU: it is not a zip archive ({exc}); an FMU is a "
            f"zip file with {_MODEL_DESCRIPTION} at its root"
        ) from None
    for info in infos:
        reason = _unsafe_member(info)
        if reason:
            raise FMUError(
                f"FMUBlock: {path.name} is refused: its member {info.filename!r} would be "
                f"written outside the extraction folder ({reason}); nothing was extracted"
            )
    names = [i.filename for i in infos]
    if _MODEL_DESCRIPTION not in names:
        shown = ", ".join(names[:5]) + (", ..." if len(names) > 5 else "")
        raise FMUError(
            f"FMUBlock: {path.name} is not an FMU: the archive has no {_MODEL_DESCRIPTION} at "
            f"its root (it holds: {shown or 'nothing'})"
        )


def _read_fmi_version(path: Path) -> str:
    """The ``fmiVersion`` attribute of the model description (FMUError if malformed)."""
    import xml.etree.ElementTree as ET

    try:
        if path.is_dir():
            text = (path / _MODEL_DESCRIPTION).read_bytes()
        else:
            with zipfile.ZipFile(path) as archive:
                text = archive.read(_MODEL_DESCRIPTION)
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise FMUError(
            f"FMUBlock: {path.name}: {_MODEL_DESCRIPTION} is malformed XML: {exc}"
        ) from None
    if root.tag != "fmiModelDescription":
        raise FMUError(
            f"FMUBlock: {path.name}: {_MODEL_DESCRIPTION} has the root element <{root.tag}>, "
            "expected <fmiModelDescription>"
        )
    version = root.get("fmiVersion")
    if version is None:
        raise FMUError(f"FMUBlock: {path.name}: {_MODEL_DESCRIPTION} has no fmiVersion attribute")
    return version


def _has_feedthrough(model_description: Any, outputs: set[str]) -> bool:
    """Whether an output (by variable name) depends directly on an input (ModelStructure)."""
    has_inputs = any(v.causality == "input" for v in model_description.modelVariables)
    if not has_inputs:
        return False
    for unknown in model_description.outputs:
        if unknown.variable is None or unknown.variable.name not in outputs:
            continue
        if unknown.dependencies is None:  # FMI 2.0: no list means "depends on every known"
            return True
        if any(dep.causality == "input" for dep in unknown.dependencies):
            return True
    return False


class FMUBlock(Block):
    """An FMI 2.0 Co-Simulation FMU as a block of the diagram.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file, or a folder with an extracted FMU.
    parameters : mapping of name to value, optional
        Start values set after instantiation: any variable with causality ``parameter``
        (or an input's start value). A vector parameter ``p[1]..p[n]`` may be given as
        ``{"p": [..n values..]}``. Unknown names are an error listing what is settable.
    instance_name : str, optional
        FMI instance name (default: the model identifier).
    direct_feedthrough : bool, optional
        Override the feedthrough flag read from ``<ModelStructure>`` (an output that lists
        an input in ``dependencies``, or that has no ``dependencies`` attribute, means
        feedthrough).
    sample_period : float, optional
        Communication step T (s) of this FMU when it is slower than the master's step.
    tolerance : float, optional
        Relative tolerance passed to ``fmi2SetupExperiment``.
    logging_on : bool
        ``loggingOn`` of ``fmi2Instantiate`` (the FMU's debug logging). Errors are logged by
        well-behaved FMUs either way; messages are kept, not printed (see :attr:`log`).

    Ports
    -----
    in: one per Real input (or vector of inputs) of the FMU, unit from the FMU. out: one per
    Real output (or vector of outputs). :attr:`port_map` gives the FMU variables of each port.

    States: inside the FMU. Maths: whatever the FMU computes over each ``fmi2DoStep``; the
    inputs are held over the step (the master's zero-order hold).
    """

    def __init__(
        self,
        path: str | Path,
        parameters: Mapping[str, Any] | None = None,
        *,
        instance_name: str | None = None,
        direct_feedthrough: bool | None = None,
        sample_period: float | None = None,
        tolerance: float | None = None,
        logging_on: bool = False,
    ) -> None:
        import fmpy

        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"FMUBlock: no FMU at {str(self.path)!r}")
        check_fmu_archive(self.path)
        version = _read_fmi_version(self.path)
        if version != "2.0":
            raise FMUError(
                f"FMUBlock: {self.path.name} is an FMI {version} FMU; FMUBlock supports FMI 2.0 "
                "Co-Simulation only (export the model as FMI 2.0 CS)"
            )
        try:
            md = fmpy.read_model_description(str(self.path), validate=False)
        except Exception as exc:
            raise FMUError(
                f"FMUBlock: cannot read the model description of {self.path.name}: "
                f"{type(exc).__name__}: {exc}"
            ) from exc
        if md.coSimulation is None:
            raise FMUError(
                f"FMUBlock: {self.path.name} has no Co-Simulation interface (Model Exchange "
                "only); FMUBlock needs an FMI 2.0 Co-Simulation FMU"
            )
        platforms = fmpy.supported_platforms(str(self.path))
        if fmpy.platform not in platforms:
            raise FMUError(
                f"FMUBlock: {self.path.name} has no binary for this platform ({fmpy.platform}); "
                f"it supports {', '.join(platforms) or 'none'}"
                + (" (it ships C sources: try `fmpy compile`)" if "c-code" in platforms else "")
            )
        self.model_description = md
        self.model_identifier: str = md.coSimulation.modelIdentifier
        self.instance_name = instance_name or self.model_identifier
        self.tolerance = tolerance
        self.logging_on = bool(logging_on)
        self.sample_period = sample_period

        variables = md.modelVariables
        real_in = [v for v in variables if v.causality == "input" and v.type == "Real"]
        real_out = [v for v in variables if v.causality == "output" and v.type == "Real"]
        #: names of the FMU's non-Real inputs and outputs, which have no port
        self.unmapped: list[str] = [
            v.name for v in variables if v.causality in ("input", "output") and v.type != "Real"
        ]
        self._in_map = _group_ports(real_in)
        self._out_map = _group_ports(real_out)
        self.port_map: dict[str, FMUPort] = {p.name: p for p in self._in_map + self._out_map}
        self.input_ports = {
            p.name: Port(len(p.value_references), p.unit, p.description) for p in self._in_map
        }
        self.output_ports = {
            p.name: Port(len(p.value_references), p.unit, p.description) for p in self._out_map
        }
        if direct_feedthrough is None:
            direct_feedthrough = _has_feedthrough(md, {v.name for v in real_out})
        self.direct_feedthrough = bool(direct_feedthrough)
        self._parameters = self._resolve_parameters(dict(parameters or {}))

        # extract once; the folder is removed when the block is garbage-collected
        if self.path.is_dir():
            self.unzip_directory = self.path
        else:
            self.unzip_directory = Path(fmpy.extract(str(self.path)))
            weakref.finalize(self, shutil.rmtree, str(self.unzip_directory), ignore_errors=True)

        #: the FMU's log messages of the current run, oldest first ("[status] category: text")
        self.log: collections.deque[str] = collections.deque(maxlen=200)
        self._fmu: Any = None
        self._healthy = False
        self._callbacks: Any = None
        self._t = math.nan
        self._setup_buffers()

    # -- construction helpers ------------------------------------------------------------

    def _resolve_parameters(self, given: dict[str, Any]) -> list[tuple[Any, Any]]:
        """Return ``[(variable, value)]`` for the given start values, or raise listing names."""
        by_name = {v.name: v for v in self.model_description.modelVariables}
        settable = {
            name: v
            for name, v in by_name.items()
            if v.causality in ("parameter", "input") and v.variability != "constant"
        }
        vectors: dict[str, list[Any]] = {}
        for name, v in settable.items():
            m = _ELEMENT.match(name)
            if m:
                vectors.setdefault(m.group(1), []).append((int(m.group(2)), v))
        resolved: list[tuple[Any, Any]] = []
        problems: list[str] = []
        for name, value in given.items():
            if name in settable:
                resolved.append((settable[name], value))
            elif name in vectors and np.ndim(value) == 1:
                elements = sorted(vectors[name], key=lambda e: e[0])
                if len(value) != len(elements):
                    problems.append(
                        f"{name!r} has {len(elements)} elements in the FMU, got {len(value)} values"
                    )
                    continue
                resolved += [(v, x) for (_, v), x in zip(elements, value, strict=True)]
            elif name in by_name:
                v = by_name[name]
                problems.append(
                    f"{name!r} cannot be set (causality {v.causality}, variability {v.variability})"
                )
            else:
                problems.append(f"unknown variable {name!r}")
        if problems:
            names = sorted(
                {
                    (_ELEMENT.match(n).group(1) + "[..]") if _ELEMENT.match(n) else n
                    for n, v in settable.items()
                    if v.causality == "parameter"
                }
            )
            raise FMUError(
                f"FMUBlock {self.path.name}: "
                + "; ".join(problems)
                + f". Settable parameters: {', '.join(names) or 'none'}"
            )
        for v, value in resolved:
            if v.type == "Real" and not (
                isinstance(value, (int, float)) and not isinstance(value, bool)
            ):
                raise FMUError(
                    f"FMUBlock {self.path.name}: parameter {v.name!r} is Real, got {value!r}"
                )
            self._check_range(v, value)
        return resolved

    def _check_range(self, variable: Any, value: Any) -> None:
        """Refuse a number outside the variable's ``min``/``max`` (model description)."""
        if variable.type not in ("Real", "Integer") or isinstance(value, bool):
            return
        try:
            number = float(value)
        except (TypeError, ValueError):
            return
        lo = None if variable.min is None else float(variable.min)
        hi = None if variable.max is None else float(variable.max)
        if (
            math.isnan(number)
            or (lo is not None and number < lo)
            or (hi is not None and number > hi)
        ):
            unit = _unit_of(variable)
            accepted = (
                f"[{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"
            )
            raise FMUError(
                f"FMUBlock {self.path.name}: parameter {variable.name!r} = {value!r} {unit} is out "
                f"of range; accepted: {accepted} {unit} (the model description's min/max)"
            )

    def _setup_buffers(self) -> None:
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference

        def buffers(ports: list[FMUPort]):
            vrs = [vr for p in ports for vr in p.value_references]
            n = len(vrs)
            vr_array = (fmi2ValueReference * max(n, 1))(*vrs)
            values = (fmi2Real * max(n, 1))()
            view = np.ctypeslib.as_array(values)[:n]
            slices, pos = [], 0
            for p in ports:
                w = len(p.value_references)
                slices.append((p.name, pos, pos + w))
                pos += w
            return vr_array, values, view, n, slices

        self._in_vr, self._in_val, self._in_np, self._n_in, self._in_slices = buffers(self._in_map)
        self._out_vr, self._out_val, self._out_np, self._n_out, self._out_slices = buffers(
            self._out_map
        )
        self._outputs: dict[str, np.ndarray] = {}

    # -- FMI plumbing ------------------------------------------------------------------

    def _logger(self, env: Any, instance: bytes, status: int, category: bytes, message: bytes):
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        text = (message or b"").decode("utf-8", "replace")
        cat = (category or b"").decode("utf-8", "replace")
        self.log.append(f"[{label}] {cat}: {text}" if cat else f"[{label}] {text}")

    def _make_callbacks(self) -> Any:
        import fmpy
        from fmpy.fmi1 import (
            fmi1CallbackAllocateMemoryTYPE,
            fmi1CallbackFreeMemoryTYPE,
        )
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(self._logger)
        callbacks.allocateMemory = fmi1CallbackAllocateMemoryTYPE(fmpy.calloc)
        callbacks.freeMemory = fmi1CallbackFreeMemoryTYPE(fmpy.free)
        try:  # format the FMU's printf-style messages natively (fmpy's proxy)
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(callbacks))
        except Exception:  # noqa: BLE001 - unformatted messages are still useful
            pass
        return callbacks

    def _error(self, exc: BaseException, function: str, t: float) -> FMUError:
        status = getattr(exc, "status", None)
        label = f" with status {status} ({_STATUS[status]})" if status in range(6) else ""
        logged = list(self.log)[-10:]
        if logged:
            said = "; the FMU logged: " + " | ".join(logged)
        elif not self.logging_on:
            said = "; the FMU logged nothing (try FMUBlock(..., logging_on=True))"
        else:
            said = "; the FMU logged nothing"
        return FMUError(
            f"FMU {self.model_identifier!r} (instance {self.instance_name!r}): {function} "
            f"failed{label} at t = {t:.9g} s{said}",
            function=function,
            status=status,
            time=t,
            log=logged,
        )

    def _call(self, function: str, t: float, *args: Any) -> None:
        from fmpy.fmi1 import FMICallException

        try:
            getattr(self._fmu, function)(self._fmu.component, *args)
        except FMICallException as exc:
            self._healthy = False
            raise self._error(exc, function, t) from exc

    def _read_outputs(self, t: float) -> None:
        if self._n_out:
            self._call("fmi2GetReal", t, self._out_vr, self._n_out, self._out_val)
        view = self._out_np
        self._outputs = {name: view[lo:hi].copy() for name, lo, hi in self._out_slices}

    def _write_inputs(self, t: float, inputs: Mapping[str, np.ndarray]) -> None:
        if not self._n_in:
            return
        view = self._in_np
        for name, lo, hi in self._in_slices:
            view[lo:hi] = inputs[name]
        self._call("fmi2SetReal", t, self._in_vr, self._n_in, self._in_val)

    def _apply_parameters(self, t: float) -> None:
        from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2String, fmi2ValueReference

        for v, value in self._parameters:
            vr = (fmi2ValueReference * 1)(v.valueReference)
            if v.type == "Real":
                self._call("fmi2SetReal", t, vr, 1, (fmi2Real * 1)(float(value)))
            elif v.type in ("Integer", "Enumeration"):
                self._call("fmi2SetInteger", t, vr, 1, (fmi2Integer * 1)(int(value)))
            elif v.type == "Boolean":
                self._call("fmi2SetBoolean", t, vr, 1, (fmi2Boolean * 1)(bool(value)))
            else:
                self._call("fmi2SetString", t, vr, 1, (fmi2String * 1)(str(value).encode()))

    # -- block life cycle ----------------------------------------------------------------

    def initialize(self, t0: float) -> None:
        from fmpy.fmi2 import FMU2Slave

        self._free()
        self.log.clear()
        md = self.model_description
        try:
            self._fmu = FMU2Slave(
                guid=md.guid,
                unzipDirectory=str(self.unzip_directory),
                modelIdentifier=self.model_identifier,
                instanceName=self.instance_name,
            )
        except Exception as exc:
            raise FMUError(
                f"FMU {self.model_identifier!r}: cannot load its binary: {exc}", time=t0
            ) from exc
        try:
            self._callbacks = self._make_callbacks()
            try:
                self._fmu.instantiate(callbacks=self._callbacks, loggingOn=self.logging_on)
            except Exception as exc:
                raise self._error(exc, "fmi2Instantiate", t0) from exc
            self._healthy = True
            tol = self.tolerance
            self._call("fmi2SetupExperiment", t0, int(tol is not None), tol or 0.0, t0, 0, 0.0)
            self._apply_parameters(t0)
            self._call("fmi2EnterInitializationMode", t0)
            self._call("fmi2ExitInitializationMode", t0)
            self._read_outputs(t0)
        except BaseException:
            self._free()
            raise
        self._t = t0

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        if self._fmu is None:
            raise FMUError(f"FMU {self.model_identifier!r}: outputs() before initialize()")
        if self.direct_feedthrough:
            self._write_inputs(t, inputs)
            self._read_outputs(t)
        return self._outputs

    def step(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> None:
        if self._fmu is None:
            raise FMUError(f"FMU {self.model_identifier!r}: step() before initialize()")
        self._write_inputs(t, inputs)
        self._call("fmi2DoStep", t, t, h, 1)
        self._read_outputs(t + h)
        self._t = t + h

    def terminate(self) -> None:
        self._free()

    def _free(self) -> None:
        """Terminate (if healthy) and free the instance and the library; never raises."""
        fmu, self._fmu = self._fmu, None
        if fmu is None:
            return
        try:
            if fmu.component is not None:
                if self._healthy:
                    try:
                        fmu.fmi2Terminate(fmu.component)
                    except Exception:  # noqa: BLE001 - freeing must go on
                        pass
                fmu.fmi2FreeInstance(fmu.component)
                fmu.component = None
        finally:
            self._healthy = False
            try:
                fmu.freeLibrary()
            except Exception:  # noqa: BLE001
                pass

    def port_hint(self, role: str, port: str) -> str:
        """What the FMU has instead of the missing ``role`` (``"input"``/``"output"``) port.

        Used by :meth:`Diagram.check`: names the FMU variables the port would need and lists
        the FMU's Real inputs and outputs (by variable name), so a mismatch between an FMU
        from another tool and the diagram is explained in its own terms.
        """

        def variables(ports: list[FMUPort]) -> str:
            names = []
            for p in ports:
                vs = p.variables
                names.append(vs[0] if len(vs) == 1 else f"{vs[0]}..{vs[-1]}")
            return ", ".join(names) or "none"

        listing = (
            f"its Real inputs: {variables(self._in_map)}; its Real outputs: "
            f"{variables(self._out_map)}"
        )
        if self.unmapped:
            listing += f"; non-Real inputs/outputs without a port: {', '.join(self.unmapped)}"
        m = _ELEMENT.match(port)
        if m and m.group(1) in self.port_map:
            whole = self.port_map[m.group(1)]
            return (
                f"'{port}' is element {m.group(2)} of the FMU port '{whole.name}' (width "
                f"{len(whole.variables)}): connect the whole port '{whole.name}'"
            )
        other_role = "output" if role == "input" else "input"
        others = self._out_map if role == "input" else self._in_map
        wanted = f"{port!r}" if m else f"{port!r} or {port + '[1]'!r}.."
        text = f"the FMU {self.path.name} has no Real {role} variable {wanted}"
        if any(p.name == port for p in others):
            text += f" ('{port}' is an {other_role} of the FMU)"
        return f"{text}; {listing}"

    @property
    def instantiated(self) -> bool:
        """Whether an FMU instance is alive (between initialize and terminate)."""
        return self._fmu is not None

    def __repr__(self) -> str:
        ins = ", ".join(f"{k}[{p.width}]" for k, p in self.input_ports.items())
        outs = ", ".join(f"{k}[{p.width}]" for k, p in self.output_ports.items())
        return f"FMUBlock({self.path.name!r}; in: {ins or '-'}; out: {outs or '-'})"
