"""The paper's experiments as data, built into diagrams and run.

A :class:`Scenario` says what the plant carries and what happens to it; the controller
registry (:mod:`nnpid_cosim.controllers`) says what controls it. :func:`build_diagram`
wires the closed loop::

    reference (Constant q_ref) --r--> controller --u--> plant (arm or FMU) --q--+
                                         ^                 ^ tau_d             |
                                         |            disturbance              |
                                         +----y---- [measurement noise] <------+

and :func:`run_scenario` runs it and returns a :class:`ScenarioRun` with the traces.

Faults (optional fields of :class:`Scenario`, none in the four experiments): a sensor
dropout (:class:`SensorDropoutFault`, the measured angles frozen for a period, between the
sensor and the controller), a stuck actuator (:class:`StuckActuatorFault`, commands stuck at
the drive's limit for a period, between the controller and the plant) and a payload change
(:class:`PayloadChangeFault`, the payload jumps during the run; analytical plant only, the
FMU's payload is a fixed parameter), a measurement spike (:class:`SensorSpikeFault`, an offset
added to the measured angles for a moment) and plant parameters other than the benchmark's
(``plant_parameters``, for the mismatch task). A learning controller's weights are watched: weights
that become non-finite or exceed :data:`WEIGHT_LIMIT` stop the run, which is then returned
as diverged with the time, like a NaN reaching the plant.

Scenarios (docs/architecture.md section 5): every run starts at rest at
q0 = [0, -90, 0, 0] deg (hanging) with a reference step at t = 0 to
q_ref = [45, -30, 60, 30] deg, control period and communication step 1 ms, 5 s:

- ``no-load``: payload 0 kg;
- ``disturbance``: no load; at t = 2.0 s a torque pulse of -10 N m on every joint for
  50 ms (the paper's "instantaneous noise at 2 s");
- ``max-load``: payload 2.0 kg;
- ``sensor-noise`` (beyond the paper): no load, white noise of sigma 0.05 deg on every
  measured angle, seeded from the run's seed.

Tasks that are not actuator-bound (beyond the paper; :data:`nnpid_cosim.experiments.tasks.TASKS`,
looked up by :func:`get_scenario` like the four; no load unless said, 5 s):

- ``small-step``: from rest at the hanging pose a 5 deg step on every joint;
- ``point-to-point``: a quintic move (:class:`~nnpid_cosim.blocks.references.QuinticMove`)
  from the hanging pose to q_ref in 1 s;
- ``sine-tracking``: from rest at q_ref, q_ref + 10 deg sin(2 pi 0.5 Hz t) on every joint;
- ``payload-change``: from rest at q_ref, holding q_ref; the payload jumps 0 -> 2 kg at 2.5 s.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nnpid_cosim.blocks import (
    Constant,
    MeasurementNoise,
    PayloadChange,
    Pulse,
    SensorDropout,
    StuckActuator,
    Sum,
    TorquePulse,
)
from nnpid_cosim.blocks.base import Block
from nnpid_cosim.constants import DEFAULT_SEED, STEP, WEIGHT_LIMIT
from nnpid_cosim.constants import RUN_MODES as _DIAGRAM_RUN_MODES
from nnpid_cosim.diagram import (
    AccelerationError,
    Diagram,
    SimulationError,
    SimulationResult,
)
from nnpid_cosim.diagram.errors import run_status_of
from nnpid_cosim.diagram.watch import WeightCheck, weight_check
from nnpid_cosim.errors import check_run_mode
from nnpid_cosim.plants import N_JOINTS
from nnpid_cosim.run_status import RunStatus
from nnpid_cosim.seeds import resolve_seed
from nnpid_cosim.traces import TRACE_COLUMNS, trace_array, write_trace

from .scenario_records import (
    PLANTS,
    SCENARIOS,
    PayloadChangeFault,
    Scenario,
    SensorDropoutFault,
    SensorSpikeFault,
    StuckActuatorFault,
    TorqueDisturbance,
    check_plant,
    get_scenario,
    noise_seed,
    with_overrides,
)

__all__ = [
    "PLANTS",
    "check_plant",
    "RUN_MODES",
    "SCENARIOS",
    "WEIGHT_LIMIT",
    "PayloadChangeFault",
    "Scenario",
    "ScenarioRun",
    "SensorDropoutFault",
    "SensorSpikeFault",
    "StuckActuatorFault",
    "TorqueDisturbance",
    "WeightCheck",
    "build_diagram",
    "check_mode",
    "get_scenario",
    "noise_seed",
    "run_scenario",
    "scenario_record",
    "weight_check",
    "with_overrides",
]

#: How a scenario's diagram can be run (:meth:`Diagram.run`'s ``mode``): accelerated when it
#: can (``"auto"``, the default), the Python master (``"normal"``) or one compiled C loop
#: (``"accelerated"``, analytical plant).
RUN_MODES = _DIAGRAM_RUN_MODES

#: Every joint (1-based): the default joints of a fault.


def _plant_block(plant: str, scenario: Scenario, fmu_path: str | Path | None) -> Block:
    check_plant(plant)
    if plant == "analytical":
        from nnpid_cosim.blocks.arm import ArmPlantBlock

        return ArmPlantBlock(
            payload=scenario.payload,
            q0=np.array(scenario.q0),
            payload_input=scenario.payload_change is not None,
            parameters=dict(scenario.plant_parameters),
        )
    if scenario.payload_change is not None:
        raise ValueError(
            f"scenario {scenario.name!r}: payload_change needs plant='analytical'; the FMU's "
            "payload is a fixed parameter (it cannot change during a run)"
        )
    from nnpid_cosim.blocks.fmu import FMUBlock  # plant == "fmu"
    from nnpid_cosim.fmus import ensure_fmu

    path = ensure_fmu() if fmu_path is None else Path(fmu_path)
    parameters = {**dict(scenario.plant_parameters), "payload": scenario.payload}
    parameters.update({f"q0[{j + 1}]": float(v) for j, v in enumerate(scenario.q0)})
    return FMUBlock(path, parameters=parameters)


def _add_sensor_chain(d: Diagram, scenario: Scenario, seed: int) -> str:
    """Add the scenario's sensor blocks after ``plant.q`` (measurement noise, a dropout, a
    spike, in that order); returns the port the controller measures."""
    measured = "plant.q"
    if scenario.noise_sigma_deg > 0:
        sigma = math.radians(scenario.noise_sigma_deg)
        d.add("sensor", MeasurementNoise(sigma, noise_seed(seed), width=N_JOINTS, unit="rad"))
        d.connect("plant.q", "sensor.u")
        measured = "sensor.y"
    dropout = scenario.sensor_dropout
    if dropout is not None:
        d.add(
            "dropout",
            SensorDropout(
                dropout.start, dropout.duration, width=N_JOINTS, channels=dropout.joints, unit="rad"
            ),
        )
        d.connect(measured, "dropout.u")
        measured = "dropout.y"
    spike = scenario.sensor_spike
    if spike is not None:
        offset = np.full(N_JOINTS, math.radians(spike.amplitude_deg))
        d.add("spike_source", Pulse(offset, spike.start, spike.duration, unit="rad"))
        d.add("spike", Sum("++", width=N_JOINTS, unit="rad"))
        d.connect(measured, "spike.u1")
        d.connect("spike_source.y", "spike.u2")
        measured = "spike.y"
    return measured


def build_diagram(
    scenario: str | Scenario,
    controller: str | Block,
    *,
    plant: str = "analytical",
    seed: int = DEFAULT_SEED,
    step: float = STEP,
    fmu_path: str | Path | None = None,
    controller_options: Mapping[str, Any] | None = None,
) -> Diagram:
    """The closed loop of a scenario as a :class:`~nnpid_cosim.diagram.Diagram`.

    Parameters
    ----------
    scenario : str or Scenario
        A name from :data:`SCENARIOS` or a custom scenario.
    controller : str or Block
        A registry name (``pid``, ``pid-tuned``, ``nnpid``, ``ckf-nnpid``, ``nnpid-ac``,
        ``nnpid-ac-stroud``) or a controller block with ports r, y (rad) -> u (V).
    plant : {"analytical", "fmu"}
        The CasADi arm or the RobotArm4 FMU (built on demand).
    seed : int
        Seed of the controller's random initial weights and of the measurement noise
        (:func:`noise_seed` derives the noise's); default
        :data:`nnpid_cosim.constants.DEFAULT_SEED` (1000), the one default seed of every
        random block. The evaluation passes its seeds 100-119 explicitly.
    step : float
        Communication step h (s).
    fmu_path : path-like, optional
        An FMU to use instead of the project's RobotArm4.fmu.
    controller_options : mapping, optional
        Overrides of the registered controller's settings.

    Blocks are named ``reference``, ``controller``, ``plant``, ``disturbance`` and, with
    noise, ``sensor``; with faults, ``dropout`` (between the sensor and the controller),
    ``actuator`` (between the controller and the plant) and ``payload`` (into the plant's
    payload input). A controller with weights (``state["w"]``) is watched with
    :func:`weight_check`.
    """
    scenario = get_scenario(scenario)
    seed = resolve_seed(seed)
    if isinstance(controller, str):
        from nnpid_cosim.controllers import make_controller

        controller_block: Block = make_controller(
            controller, seed=seed, **dict(controller_options or {})
        )
    else:
        controller_block = controller
    d = Diagram(step=step)
    if scenario.reference is None:
        d.add("reference", Constant(np.array(scenario.q_ref), unit="rad"))
    else:
        d.add("reference", scenario.reference.block(scenario.q0, scenario.q_ref))
    d.add("controller", controller_block)
    d.add("plant", _plant_block(plant, scenario, fmu_path))
    dist = scenario.disturbance
    if dist is None:
        d.add("disturbance", Constant(np.zeros(N_JOINTS), unit="N m"))
    else:
        d.add(
            "disturbance",
            TorquePulse(amplitude=dist.amplitude, start=dist.start, duration=dist.duration),
        )
    d.connect("reference.y", "controller.r")
    d.connect("disturbance.y", "plant.tau_d")
    stuck = scenario.stuck_actuator
    if stuck is None:
        d.connect("controller.u", "plant.u")
    else:
        d.add(
            "actuator",
            StuckActuator(
                stuck.start, stuck.duration, stuck.value, width=N_JOINTS, channels=stuck.joints
            ),
        )
        d.connect("controller.u", "actuator.u")
        d.connect("actuator.y", "plant.u")
    measured = _add_sensor_chain(d, scenario, seed)
    d.connect(measured, "controller.y")
    change = scenario.payload_change
    if change is not None:
        d.add("payload", PayloadChange(change.time, change.payload, initial=scenario.payload))
        d.connect("payload.y", "plant.payload")
    state = getattr(controller_block, "state", None)
    if isinstance(state, Mapping) and "w" in state:
        d.watch("controller", weight_check())
    return d


@dataclass
class ScenarioRun:
    """Traces of one closed-loop run: a view over its :class:`SimulationResult`.

    The arrays are properties over :attr:`signals` (``q`` is ``signals["plant.q"]``, not a
    copy of it), computed once on first use.

    Attributes
    ----------
    scenario, controller, plant : str
        What ran.
    seed : int
        The run's seed.
    signals : SimulationResult
        Every recorded signal of the diagram (``reference.y``, ``plant.q``, ...; SI units),
        the result behind the arrays below: ``simulate --scenario`` writes and plots it like
        a diagram file's result.
    status : RunStatus
        ``ok``; ``diverged`` if the run stopped early because the loop blew up numerically
        (a non-finite signal reached a block, or the controller's weights diverged);
        ``failed`` if a block failed otherwise (an FMU returning fmi2Error, a plant refusing
        an input). A run stopped early keeps the samples before it.
    error : str or None
        What stopped it (the message names the block, the port and the time).
    error_record : dict or None
        The same as plain data (:meth:`SimulationError.to_dict`), for error records.
    wall_time : float
        Wall-clock time of the run (s).
    controller_block : Block
        The controller after the run (its weights and gains can be inspected).
    time : ndarray (N,)
        Sample times t_k = k h (s).
    r, q, y : ndarray (N, 4)
        Reference, true joint angles and measured angles (rad).
    u : ndarray (N, 4)
        Controller commands (V).
    tau_d : ndarray (N, 4)
        External torques (N m).
    u_applied : ndarray (N, 4) or None
        Commands the plant received when they differ from ``u`` (a stuck actuator).
    diverged, failed : bool
        ``status`` is ``diverged``, ``failed``.
    """

    scenario: str
    controller: str
    plant: str
    seed: int
    signals: SimulationResult
    status: RunStatus = RunStatus.OK
    error: str | None = None
    wall_time: float = 0.0
    controller_block: Block | None = None
    error_record: dict[str, Any] | None = None

    TRACE_COLUMNS = TRACE_COLUMNS

    def _joints(self, signal: str) -> np.ndarray:
        return np.asarray(self.signals[signal]).reshape(-1, N_JOINTS)

    @property
    def time(self) -> np.ndarray:
        """Sample times (s): ``signals.time``."""
        return self.signals.time

    @functools.cached_property
    def r(self) -> np.ndarray:
        """Reference (rad), (N, 4): ``signals["reference.y"]``."""
        return self._joints("reference.y")

    @functools.cached_property
    def q(self) -> np.ndarray:
        """True joint angles (rad), (N, 4): ``signals["plant.q"]``."""
        return self._joints("plant.q")

    @functools.cached_property
    def y(self) -> np.ndarray:
        """Measured angles (rad), (N, 4): the last sensor block's output (``spike.y``,
        ``dropout.y``, ``sensor.y``), else ``plant.q``."""
        key = next(k for k in _MEASURED if k in self.signals)
        return self._joints(key)

    @functools.cached_property
    def u(self) -> np.ndarray:
        """Controller commands (V), (N, 4): ``signals["controller.u"]``."""
        return self._joints("controller.u")

    @functools.cached_property
    def tau_d(self) -> np.ndarray:
        """External torques (N m), (N, 4): ``signals["disturbance.y"]``."""
        return self._joints("disturbance.y")

    @functools.cached_property
    def u_applied(self) -> np.ndarray | None:
        """Commands the plant received (V), (N, 4): ``signals["actuator.y"]``, or None
        without a stuck-actuator block."""
        return self._joints("actuator.y") if "actuator.y" in self.signals else None

    @property
    def diverged(self) -> bool:
        """True when :attr:`status` is ``diverged``."""
        return self.status is RunStatus.DIVERGED

    @property
    def failed(self) -> bool:
        """True when :attr:`status` is ``failed``."""
        return self.status is RunStatus.FAILED

    def to_csv(self, path: str | Path) -> Path:
        """Write the run's trace file (:mod:`nnpid_cosim.traces`: ``t`` s, ``r1..r4``,
        ``q1..q4`` deg, ``u1..u4`` V) to ``path``, atomically."""
        return write_trace(path, trace_array(self))


#: The measured-angle signals, the last sensor block first (``plant.q``: no sensor block).
_MEASURED = ("spike.y", "dropout.y", "sensor.y", "plant.q")


def run_scenario(
    scenario: str | Scenario,
    controller: str | Block,
    *,
    plant: str = "analytical",
    seed: int = DEFAULT_SEED,
    t_end: float | None = None,
    step: float = STEP,
    fmu_path: str | Path | None = None,
    controller_options: Mapping[str, Any] | None = None,
    mode: str = "auto",
) -> ScenarioRun:
    """Run one scenario with one controller and return the traces.

    Parameters are those of :func:`build_diagram`, plus ``t_end`` (s; default the
    scenario's, 5 s) and ``mode``, how the diagram is run (:data:`RUN_MODES`):
    ``"auto"`` (default) accelerated on the analytical plant and normal on the FMU (with one
    :class:`~nnpid_cosim.diagram.NotAcceleratedWarning` naming it), ``"normal"`` the Python
    master, ``"accelerated"`` the whole closed loop as one compiled C loop
    (:mod:`nnpid_cosim.diagram.accelerate`; the same traces, analytical plant only: the FMU
    has no symbolic form). A run that stops on a non-finite signal or
    on diverging controller weights is returned with ``diverged=True``; one stopped by
    another block failure with ``failed=True``; both with ``error``, ``error_record`` and
    the traces up to the failure. A diagram that cannot run at all (bad settings, a step
    that does not divide the end time or a sample period) raises; in accelerated mode so
    does one with a block that has no symbolic form
    (:class:`~nnpid_cosim.diagram.AccelerationError`, naming it).
    """
    scenario = get_scenario(scenario)
    check_plant(plant)
    check_mode(mode, plant)
    seed = resolve_seed(seed)
    t_end = scenario.t_end if t_end is None else float(t_end)
    name = controller if isinstance(controller, str) else type(controller).__name__
    diagram = build_diagram(
        scenario, controller, plant=plant, seed=seed, step=step, fmu_path=fmu_path,
        controller_options=controller_options,
    )  # fmt: skip
    record = scenario_record(diagram)
    status = RunStatus.OK
    error, error_record = None, None
    try:
        result = diagram.run(t_end, record=record, mode=mode)
    except SimulationError as exc:
        if exc.result is None:
            raise
        result, error, error_record = exc.result, str(exc), exc.to_dict()
        status = run_status_of(exc)
    return ScenarioRun(
        scenario=scenario.name, controller=name, plant=plant, seed=int(seed), status=status,
        error=error, error_record=error_record,
        wall_time=float(getattr(result, "wall_time", 0.0)),
        controller_block=diagram.blocks["controller"], signals=result,
    )  # fmt: skip


def scenario_record(diagram: Diagram) -> list[str]:
    """The signals a scenario run records (:func:`run_scenario`, and each run of
    :func:`~nnpid_cosim.experiments.scenario_batch.run_scenario_batch`): the reference, the
    arm's angles, the command, the disturbance, the outputs of the sensor-side and actuator
    blocks the scenario has, and the controller's logged learning signals."""
    record = ["reference.y", "plant.q", "controller.u", "disturbance.y"]
    record += [f"{b}.y" for b in ("sensor", "dropout", "spike", "actuator") if b in diagram.blocks]
    return record + _learning_signals(diagram.blocks["controller"])


def _learning_signals(block: Block) -> list[str]:
    """The controller's logged gains and innovation parts that the run's diagnostics need
    (``analysis.registry.controller_diagnostic_rows``): ``controller.kp``, ``.nu``,
    ``.nu_critic`` where it logs them."""
    from nnpid_cosim.diagram.logging import log_interface

    interface = log_interface(block)
    if interface is None:
        return []
    return [f"controller.{k}" for k in ("kp", "nu", "nu_critic") if k in interface[0]]


def check_mode(mode: str, plant: str = "analytical") -> str:
    """``mode`` if a scenario on ``plant`` can run in it, else an error saying what is accepted.

    Raises
    ------
    ValueError
        ``mode`` is not one of :data:`RUN_MODES`.
    AccelerationError
        ``mode="accelerated"`` on the FMU plant (an FMU has no symbolic form).
    """
    check_run_mode(mode)
    if mode == "accelerated" and plant == "fmu":
        raise AccelerationError(
            [
                "mode='accelerated' needs a symbolic (CasADi) form of every block; the block "
                "'plant' (FMUBlock, the RobotArm4 FMU) has none: run plant='fmu' with "
                "mode='normal', or the analytical plant in accelerated mode"
            ]
        )
    return mode
