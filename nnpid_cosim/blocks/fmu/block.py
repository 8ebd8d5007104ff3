"""FMUBlock: an FMI 2.0 or 3.0 FMU, Co-Simulation or Model Exchange, as a diagram block."""

from __future__ import annotations

import collections
import math
import shutil
import tempfile
import warnings
import weakref
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from nnpid_cosim.errors import accepted_text

from ...element_names import split_element
from ..base import Block, Port
from ..missing_files import build_missing
from . import archive, linearization
from .archive_limits import DEFAULT_LIMITS, ExtractionLimits, extract_checked
from .cosim import CoSimulationRun
from .description import (
    KIND_OF_TYPE,
    FMUPort,
    array_width,
    feedthrough_outputs,
    group_ports,
    has_feedthrough,
    unmapped_variables,
)
from .errors import FMUError
from .instance import FMUInstance
from .modelexchange import ModelExchangeRun
from .parameters import resolve_parameters
from .solvers import SOLVERS
from .start import start_values

__all__ = ["FMUBlock", "INTERFACES", "UNCONNECTED"]

#: Accepted ``interface`` values.
INTERFACES = ("co-simulation", "model-exchange")

#: Accepted ``unconnected`` values: refuse an unwired input, or hold it at its start value.
UNCONNECTED = ("error", "start")


#: The file name of the project's plant FMU (``nnpid_cosim.fmus.MODEL_IDENTIFIER`` + ".fmu"),
#: named in the refusal of a missing one
PROJECT_FMU = "RobotArm4.fmu"


def _missing_fmu(path: Path) -> Path:
    """The FMU a registered builder makes for the missing ``path`` (the project's default
    RobotArm4.fmu: :mod:`nnpid_cosim.blocks.missing_files`); else raise."""
    built = build_missing(path)
    if built is not None:
        return built
    hint = ""
    if path.name == PROJECT_FMU:
        hint = (
            f"; the project's {PROJECT_FMU} is built by `nnpid-cosim build-fmu` "
            "(or nnpid_cosim.fmus.build_fmu(path))"
        )
    raise FileNotFoundError(f"FMUBlock: no FMU at {str(path)!r}{hint}")


class FMUBlock(Block):
    """An FMI 2.0 or 3.0 FMU as a block of the diagram.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file, or a folder with an extracted FMU.
    parameters : mapping of name to value, optional
        Start values set after instantiation: any variable with causality ``parameter``,
        ``structuralParameter`` (FMI 3.0, set in Configuration Mode) or an input's start
        value. A vector parameter ``p[1]..p[n]`` or an FMI 3.0 array may be given as
        ``{"p": [..n values..]}``. Unknown names are an error listing what is settable.
    interface : {None, "co-simulation", "model-exchange"}
        Which interface to use. None: Co-Simulation where the FMU has it, else Model
        Exchange.
    instance_name : str, optional
        FMI instance name (default: the model identifier).
    direct_feedthrough : bool, optional
        Override the feedthrough flag. By default it is read from ``<ModelStructure>`` (an
        output that lists an input in ``dependencies``, or that has no ``dependencies``
        attribute, means feedthrough), for both interfaces, as fmpy does: the block then
        sets the inputs of ``t_k`` before it reads the outputs of ``t_k``. Only the outputs
        that depend on inputs (:attr:`feedthrough_outputs`) count: a loop closed through
        the others is not an algebraic loop (see :class:`~nnpid_cosim.blocks.Block`).
    sample_period : float, optional
        Communication step T (s) of this FMU when it is slower than the master's step.
    tolerance : float, optional
        Relative tolerance (1). Co-Simulation: passed to the FMU (``fmi2SetupExperiment``,
        ``fmi3EnterInitializationMode``). Model Exchange: the solver's relative tolerance
        (absolute tolerance ``tolerance * nominal`` per state), default 1e-6, also passed to
        the FMU.
    solver : {"cvode", "bdf", "radau"}
        Model Exchange only: SUNDIALS CVODE (BDF) through fmpy's bundled library, or scipy's
        ``BDF`` / ``Radau``.
    logging_on : bool
        ``loggingOn`` of the instantiate call (the FMU's debug logging). Errors are logged
        by well-behaved FMUs either way; messages are kept, not printed (see :attr:`log`).
    unconnected : {"error", "start"}
        What an input port left unwired in the diagram means. ``"error"`` (the default): the
        diagram check refuses it, as for any block, and suggests this option. ``"start"``:
        the port is held at the FMU's start values of its variables (or the values given in
        ``parameters``) for the whole run (:attr:`start_inputs`), as a tool that imports
        the FMU leaves an unset input at its start.
    limits : ExtractionLimits, optional
        What the archive may unpack to (total size, ratio, size of the model description;
        :class:`~nnpid_cosim.blocks.fmu.archive_limits.ExtractionLimits`, default 1 GiB,
        200:1, 50 MB). The shared library is checked before it is loaded
        (:mod:`nnpid_cosim.plants.sharedlib`: ELF header, class and machine of this
        process, truncation).

    Ports
    -----
    in: one per input variable (or vector of inputs, or FMI 3.0 array) of a numeric type,
    unit from the FMU; out: the same for outputs. Integer and Boolean variables are ports
    whose :attr:`~nnpid_cosim.blocks.Port.kind` says so. :attr:`port_map` gives the FMU
    variables of each port; :attr:`unmapped` lists the String, Binary and Clock variables
    that have no port.

    States: inside the FMU (Co-Simulation) or integrated by the block (Model Exchange,
    :mod:`~nnpid_cosim.blocks.fmu.modelexchange`; :meth:`get_state` / :meth:`set_state`
    read and set its continuous states, and ``Diagram.linearize`` linearises it,
    :mod:`~nnpid_cosim.blocks.fmu.linearization`). Maths: whatever the FMU computes; the
    inputs are held over each communication step (the master's zero-order hold).
    """

    def __init__(
        self,
        path: str | Path,
        parameters: Mapping[str, Any] | None = None,
        *,
        interface: str | None = None,
        instance_name: str | None = None,
        direct_feedthrough: bool | None = None,
        sample_period: float | None = None,
        tolerance: float | None = None,
        solver: str = "cvode",
        logging_on: bool = False,
        unconnected: str = "error",
        limits: ExtractionLimits = DEFAULT_LIMITS,
    ) -> None:
        import fmpy

        if unconnected not in UNCONNECTED:
            raise ValueError(
                f"FMUBlock: unconnected must be one of {', '.join(map(repr, UNCONNECTED))}, "
                f"got {unconnected!r}"
            )

        self.path = Path(path)
        if not self.path.exists():
            self.path = _missing_fmu(self.path)
        archive.check_fmu_archive(self.path, limits)
        name = self.path.name
        version = archive.read_fmi_version(self.path)
        if version == "2.0":
            major = 2
        elif version.startswith("3."):
            major = 3
        else:
            raise FMUError(
                f"FMUBlock: {name} is an FMI {version} FMU; FMUBlock supports FMI 2.0 and 3.0 "
                "(Co-Simulation and Model Exchange)"
            )
        try:
            md = fmpy.read_model_description(str(self.path), validate=False)
        except Exception as exc:
            raise FMUError(
                f"FMUBlock: cannot read the model description of {name}: "
                f"{type(exc).__name__}: {exc}"
            ) from exc
        self.model_description = md
        self.fmi_version = version
        self.interface = self._choose_interface(md, interface)
        if solver not in SOLVERS:
            raise ValueError(f"FMUBlock: solver {solver!r}; " + accepted_text(SOLVERS))
        if tolerance is not None and not (isinstance(tolerance, (int, float)) and tolerance > 0):
            raise ValueError(f"FMUBlock: tolerance must be a number > 0, got {tolerance!r}")
        self._refuse_clocks(md)
        spec = md.coSimulation if self.interface == "co-simulation" else md.modelExchange
        self.model_identifier: str = spec.modelIdentifier
        self._check_binary(major)

        self.instance_name = instance_name or self.model_identifier
        self.tolerance = tolerance
        self.solver = solver
        self.logging_on = bool(logging_on)
        self.sample_period = sample_period

        given = dict(parameters or {})
        by_vr = {v.valueReference: v for v in md.modelVariables}
        values = {k: v for k, v in given.items() if np.ndim(v) == 0}
        widths = {v.name: array_width(v, by_vr, values) for v in md.modelVariables}
        ins = [v for v in md.modelVariables if v.causality == "input" and v.type in KIND_OF_TYPE]
        outs = [v for v in md.modelVariables if v.causality == "output" and v.type in KIND_OF_TYPE]
        #: (name, type, causality) of the variables without a port (String, Binary, Clock)
        self.unmapped: list[tuple[str, str, str]] = unmapped_variables(md)
        if self.unmapped:
            listed = ", ".join(f"{n} ({t} {c})" for n, t, c in self.unmapped)
            warnings.warn(
                f"FMUBlock {name}: these variables have no port (FMUBlock maps numbers, not "
                f"String, Binary or Clock values) and keep their start values: {listed}",
                stacklevel=2,
            )
        self._in_map = group_ports(ins, widths)
        self._out_map = group_ports(outs, widths)
        self.port_map: dict[str, FMUPort] = {p.name: p for p in self._in_map + self._out_map}
        self.input_ports = {p.name: self._port(p) for p in self._in_map}
        self.output_ports = {p.name: self._port(p) for p in self._out_map}
        #: output ports that depend directly on inputs (ModelStructure); the master counts
        #: the block as feedthrough only when one of them is wired
        self.feedthrough_outputs = feedthrough_outputs(md, self._out_map)
        if direct_feedthrough is None:
            direct_feedthrough = has_feedthrough(md, {v.name for v in outs})
        self.direct_feedthrough = bool(direct_feedthrough)
        self._parameters = resolve_parameters(name, md, given, widths)
        self.unconnected = unconnected
        #: with ``unconnected="start"``: the value every input port is held at when unwired
        self.start_inputs: dict[str, np.ndarray] = (
            start_values(name, self._in_map, md, given) if unconnected == "start" else {}
        )
        self.optional_inputs = frozenset(self.start_inputs)
        self.unconnected_hint = (
            None if unconnected == "start" else
            "FMUBlock(..., unconnected='start') (unconnected = \"start\" in a diagram file) "
            "holds every unwired input at the FMU's start value"
        )  # fmt: skip

        # extract once; the folder is removed when the block is garbage-collected
        if self.path.is_dir():
            self.unzip_directory = self.path
        else:
            self.unzip_directory = Path(tempfile.mkdtemp(prefix="fmu-"))
            weakref.finalize(self, shutil.rmtree, str(self.unzip_directory), ignore_errors=True)
            try:
                extract_checked(self.path, self.unzip_directory, f"FMUBlock: {name}", limits)
            except ValueError as exc:
                raise FMUError(str(exc)) from None
        self._check_library(major)

        #: the FMU's log messages of the current run, oldest first ("[status] category: text")
        self.log: collections.deque[str] = collections.deque(maxlen=200)
        self._fmi_major = major
        self._instance: FMUInstance | None = None
        self._run: CoSimulationRun | ModelExchangeRun | None = None
        self._last_run: CoSimulationRun | ModelExchangeRun | None = None
        self._t = math.nan

    # -- construction helpers ------------------------------------------------------------

    def _choose_interface(self, md: Any, interface: str | None) -> str:
        has = [
            i
            for i, spec in zip(INTERFACES, (md.coSimulation, md.modelExchange), strict=True)
            if spec is not None
        ]
        name = self.path.name
        if interface is not None and interface not in INTERFACES:
            raise ValueError(
                f"FMUBlock: interface {interface!r}; " + accepted_text(("None", *INTERFACES))
            )
        if not has:
            extra = (
                " (it has Scheduled Execution only, which is driven by clocks; clocks are not "
                "supported)"
                if getattr(md, "scheduledExecution", None) is not None
                else ""
            )
            raise FMUError(
                f"FMUBlock: {name} has neither a Co-Simulation nor a Model Exchange "
                f"interface{extra}; FMUBlock needs one of them"
            )
        if interface is None:
            return has[0]
        if interface not in has:
            raise FMUError(
                f"FMUBlock: {name} has no {interface} interface; it has: {', '.join(has)}"
            )
        return interface

    def _refuse_clocks(self, md: Any) -> None:
        inputs = [v.name for v in md.modelVariables if v.type == "Clock" and v.causality == "input"]
        if inputs:
            raise FMUError(
                f"FMUBlock: {self.path.name} has input clocks ({', '.join(inputs)}) that the "
                "importer must activate; clocks are not supported (FMUBlock runs FMI 3.0 "
                "FMUs without clocks, or with output clocks only)"
            )

    def _check_binary(self, major: int) -> None:
        import fmpy

        wanted = archive.binary_path(major, self.model_identifier)
        names = archive.archive_names(self.path)
        if wanted not in names:
            platforms = fmpy.supported_platforms(str(self.path))
            raise FMUError(
                f"FMUBlock: {self.path.name} has no binary for this platform ({fmpy.platform}): "
                f"{wanted} is missing; it supports {', '.join(platforms) or 'none'}"
                + (" (it ships C sources: try `fmpy compile`)" if "c-code" in platforms else "")
            )

    def _check_library(self, major: int) -> None:
        """Refuse a shared library that cannot be loaded safely (before any dlopen)."""
        from nnpid_cosim.plants.sharedlib import SharedLibraryError, check_shared_library

        member = archive.binary_path(major, self.model_identifier)
        library = self.unzip_directory / member
        try:
            check_shared_library(library)
        except SharedLibraryError as exc:
            reason = str(exc).replace(f"shared library {library} is refused: ", "")
            raise FMUError(
                f"FMUBlock: {self.path.name}: its shared library {member} is refused: {reason}"
            ) from None

    @staticmethod
    def _port(p: FMUPort) -> Port:
        return Port(p.width, p.unit, p.description, kind=p.kind)

    # -- block life cycle ----------------------------------------------------------------

    def initialize(self, t0: float) -> None:
        self._free()
        self.log.clear()
        fmu = FMUInstance(
            fmi_major=self._fmi_major,
            interface=self.interface,
            model_description=self.model_description,
            unzip_directory=self.unzip_directory,
            model_identifier=self.model_identifier,
            instance_name=self.instance_name,
            logging_on=self.logging_on,
            log=self.log,
        )
        self._instance = fmu
        if self.interface == "co-simulation":
            run: Any = CoSimulationRun(fmu, self._in_map, self._out_map, self.direct_feedthrough)
            tolerance = self.tolerance
        else:
            tolerance = 1e-6 if self.tolerance is None else self.tolerance
            run = ModelExchangeRun(fmu, self._in_map, self._out_map, self.direct_feedthrough,
                                   self.solver, tolerance)  # fmt: skip
        try:
            run.initialize(t0, self._parameters, tolerance)
        except BaseException:
            self._free()
            raise
        self._run = run
        self._t = t0

    def outputs(self, t: float, inputs: Mapping[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        if self._run is None:
            raise FMUError(f"FMU {self.model_identifier!r}: outputs() before initialize()")
        if inputs is not None and self.start_inputs:
            inputs = {**self.start_inputs, **inputs}
        return self._run.outputs(t, inputs)

    def step(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> None:
        if self._run is None:
            raise FMUError(f"FMU {self.model_identifier!r}: step() before initialize()")
        if self.start_inputs:
            inputs = {**self.start_inputs, **inputs}
        self._run.step(t, h, inputs)
        self._t = t + h

    def terminate(self) -> None:
        self._free()

    # -- linearising (Model Exchange; see .linearization) ---------------------------------

    def linearization_refusal(self) -> str | None:
        """Why ``Diagram.linearize`` cannot linearise this block (Co-Simulation), or None."""
        return linearization.refusal(self)

    def jacobians(self, t: float, h: float, inputs: Mapping[str, np.ndarray]) -> tuple:
        """``(A_d, B_d, C, D, method)`` of one step h (s) at the current state and
        ``inputs``: the FMU's continuous linearisation (directional derivatives, or finite
        differences) discretised with a zero-order hold; the FMU is left as it was
        (:mod:`~nnpid_cosim.blocks.fmu.linearization`)."""
        self._need_model_exchange("jacobians()")
        return linearization.discrete_jacobians(self, t, h, inputs)

    def get_state(self) -> np.ndarray:
        """Model Exchange: the FMU's continuous states (their units: :meth:`state_names`)."""
        run = self._need_model_exchange("get_state()")
        return linearization.read_states(run.fmu, self._t)

    def set_state(self, x: np.ndarray) -> None:
        """Model Exchange: set the FMU's continuous states; the integrator restarts there."""
        run = self._need_model_exchange("set_state()")
        linearization.write_states(run.fmu, self._t, x)
        run.integrator.reset(self._t)

    def state_names(self) -> list[str]:
        """The names of the FMU's state variables, in the order of its continuous states."""
        return [u.variable.derivative.name if u.variable.derivative is not None else
                u.variable.name for u in self.model_description.derivatives]  # fmt: skip

    def _need_model_exchange(self, what: str) -> ModelExchangeRun:
        refused = linearization.refusal(self)
        if refused:
            raise FMUError(f"FMU {self.model_identifier!r}: {what}: the block {refused}")
        if not isinstance(self._run, ModelExchangeRun):  # None: not initialised yet
            raise FMUError(f"FMU {self.model_identifier!r}: {what} before initialize()")
        return self._run

    def _free(self) -> None:
        """Terminate (if healthy) and free the instance and the library; never raises."""
        instance, self._instance = self._instance, None
        run, self._run = self._run, None
        if run is not None:
            self._last_run = run
            if getattr(run, "integrator", None) is not None:
                run.integrator = None  # CVode's memory goes before the library it calls
        if instance is not None:
            instance.close()

    @property
    def instantiated(self) -> bool:
        """Whether an FMU instance is alive (between initialize and terminate)."""
        return self._instance is not None and self._instance.fmu is not None

    @property
    def event_counts(self) -> dict[str, int]:
        """Model Exchange: events handled in the current (or last) run, by kind."""
        run = self._run if self._run is not None else self._last_run
        return dict(getattr(run, "event_counts", {}))

    # -- messages ------------------------------------------------------------------------

    def port_hint(self, role: str, port: str) -> str:
        """What the FMU has instead of the missing ``role`` (``"input"``/``"output"``) port.

        Used by :meth:`Diagram.check`: names the FMU variables the port would need and lists
        the FMU's inputs and outputs (by variable name), so a mismatch between an FMU from
        another tool and the diagram is explained in its own terms.
        """

        def variables(ports: list[FMUPort]) -> str:
            names = []
            for p in ports:
                vs = p.variables
                names.append(vs[0] if len(vs) == 1 else f"{vs[0]}..{vs[-1]}")
            return ", ".join(names) or "none"

        listing = (
            f"its Real inputs: {variables([p for p in self._in_map if p.kind == 'real'])}; "
            f"its Real outputs: {variables([p for p in self._out_map if p.kind == 'real'])}"
        )
        typed = [p for p in self._in_map + self._out_map if p.kind != "real"]
        if typed:
            listing += "; Integer/Boolean ports: " + ", ".join(
                f"{p.name} ({p.type})" for p in typed
            )
        if self.unmapped:
            listing += "; without a port: " + ", ".join(f"{n} ({t})" for n, t, _ in self.unmapped)
        base, index = split_element(port)
        if index is not None and base in self.port_map:
            whole = self.port_map[base]
            return (
                f"'{port}' is element {index} of the FMU port '{whole.name}' (width "
                f"{whole.width}): connect the whole port '{whole.name}'"
            )
        other_role = "output" if role == "input" else "input"
        others = self._out_map if role == "input" else self._in_map
        wanted = f"{port!r}" if index is not None else f"{port!r} or {port + '[1]'!r}.."
        text = f"the FMU {self.path.name} has no Real {role} variable {wanted}"
        if any(p.name == port for p in others):
            text += f" ('{port}' is an {other_role} of the FMU)"
        return f"{text}; {listing}"

    def __repr__(self) -> str:
        def show(ports: Mapping[str, Port]) -> str:
            return ", ".join(
                f"{k}[{p.width}]" + ("" if p.kind == "real" else f":{p.kind}")
                for k, p in ports.items()
            )

        text = (
            f"FMUBlock({self.path.name!r}, FMI {self.fmi_version} {self.interface}; "
            f"in: {show(self.input_ports) or '-'}; out: {show(self.output_ports) or '-'}"
        )
        if self.unmapped:
            text += "; no port: " + ", ".join(f"{n} ({t})" for n, t, _ in self.unmapped)
        return text + ")"
