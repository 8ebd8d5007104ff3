"""The scenarios as data: the records of what the plant carries and what happens to it.

A :class:`Scenario` holds the payload, the torque disturbance, the measurement noise, the
faults (:class:`SensorDropoutFault`, :class:`StuckActuatorFault`, :class:`PayloadChangeFault`,
:class:`SensorSpikeFault`), the reference and the plant's parameters of one experiment;
:data:`SCENARIOS` holds the paper's four, and :func:`get_scenario` looks up those and the
tasks (:data:`nnpid_cosim.experiments.tasks.TASKS`). Building a scenario into a diagram and
running it is :mod:`nnpid_cosim.experiments.scenarios`, which re-exports every name here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from nnpid_cosim.blocks.faults import PayloadChange, fault_window
from nnpid_cosim.blocks.references import QuinticMove, SineWave, StepSequence
from nnpid_cosim.constants import DURATION, U_MAX
from nnpid_cosim.errors import check_choice, choice_message
from nnpid_cosim.plants import N_JOINTS, Q0_HANGING, Q_REF
from nnpid_cosim.plants.checks import check_payload

__all__ = [
    "JOINTS",
    "PLANTS",
    "SCENARIOS",
    "PayloadChangeFault",
    "Scenario",
    "SensorDropoutFault",
    "SensorSpikeFault",
    "StuckActuatorFault",
    "TorqueDisturbance",
    "check_plant",
    "get_scenario",
    "noise_seed",
    "with_overrides",
]

JOINTS: tuple[int, ...] = tuple(range(1, N_JOINTS + 1))

#: Plants a scenario can run on.
PLANTS = ("analytical", "fmu")


def check_plant(plant: Any, *, error: type[Exception] = ValueError) -> str:
    """Return ``plant`` if it is one of :data:`PLANTS`, else raise ``error``:
    ``unknown plant 'lego'; accepted: analytical, fmu``.

    The one check of a plant name: ``run_scenario``, ``run_scenario_batch``, ``plant_block``,
    the sweep's runs and sweep specs call it.
    """
    return check_choice("plant", plant, PLANTS, error=error)


@dataclass(frozen=True)
class TorqueDisturbance:
    """A rectangular external torque pulse on every joint.

    Parameters
    ----------
    amplitude : float
        Torque during the pulse (N m), the same on every joint.
    start : float
        Start time (s).
    duration : float
        Length (s).
    """

    amplitude: float = -10.0
    start: float = 2.0
    duration: float = 0.05


def _check_joints(joints: tuple[int, ...], what: str) -> None:
    if not joints or not all(
        isinstance(j, int) and not isinstance(j, bool) and 1 <= j <= N_JOINTS for j in joints
    ):
        raise ValueError(
            f"{what}: joints must be a non-empty tuple of joint numbers 1..{N_JOINTS}, "
            f"got {joints!r}"
        )


@dataclass(frozen=True)
class SensorDropoutFault:
    """The measured angles freeze for a period (see :class:`~nnpid_cosim.blocks.SensorDropout`).

    Parameters
    ----------
    start : float
        Start of the dropout (s).
    duration : float
        Length (s), > 0 (``inf``: to the end of the run).
    joints : tuple of int
        The joints (1..4) whose measurement freezes. Default all.
    """

    start: float = 1.0
    duration: float = 0.5
    joints: tuple[int, ...] = JOINTS

    def __post_init__(self) -> None:
        fault_window(self.start, self.duration, "SensorDropoutFault")
        _check_joints(self.joints, "SensorDropoutFault")


@dataclass(frozen=True)
class StuckActuatorFault:
    """Drive commands stuck at a value for a period (see
    :class:`~nnpid_cosim.blocks.StuckActuator`).

    Parameters
    ----------
    start : float
        Start of the fault (s).
    duration : float
        Length (s), > 0 (``inf``: to the end of the run).
    value : float
        The stuck command (V); default +5 V, the drive's limit.
    joints : tuple of int
        The stuck joints (1..4). Default all.
    """

    start: float = 1.0
    duration: float = 0.5
    value: float = U_MAX
    joints: tuple[int, ...] = JOINTS

    def __post_init__(self) -> None:
        fault_window(self.start, self.duration, "StuckActuatorFault")
        if not (isinstance(self.value, (int, float)) and math.isfinite(self.value)):
            raise ValueError(
                f"StuckActuatorFault: value must be a finite voltage, got {self.value!r}"
            )
        _check_joints(self.joints, "StuckActuatorFault")


@dataclass(frozen=True)
class PayloadChangeFault:
    """The payload jumps during the run (see :class:`~nnpid_cosim.blocks.PayloadChange`).

    Parameters
    ----------
    time : float
        Instant of the change (s).
    payload : float
        Payload from then on (kg), in [0, 50] kg; the scenario's ``payload`` is the one
        before.
    """

    time: float = 2.0
    payload: float = 2.0

    def __post_init__(self) -> None:
        PayloadChange(self.time, self.payload)  # validates, naming the accepted range


@dataclass(frozen=True)
class SensorSpikeFault:
    """An offset added to every measured angle for a moment (a spike on the sensor).

    Parameters
    ----------
    start : float
        Start of the spike (s).
    duration : float
        Its length (s), > 0.
    amplitude_deg : float
        The offset (deg), finite.
    """

    start: float = 2.0
    duration: float = 0.02
    amplitude_deg: float = 10.0

    def __post_init__(self) -> None:
        fault_window(self.start, self.duration, "SensorSpikeFault")
        if not math.isfinite(self.amplitude_deg):
            raise ValueError(
                f"SensorSpikeFault amplitude_deg must be finite (deg), got {self.amplitude_deg!r}"
            )


@dataclass(frozen=True)
class Scenario:
    """One experiment: the plant's load, its disturbances and the step to follow.

    Parameters
    ----------
    name : str
        Registry name.
    description : str
        One line for tables and figures.
    payload : float
        Point mass at the tip (kg).
    disturbance : TorqueDisturbance or None
        External torque pulse, if any.
    noise_sigma_deg : float
        Standard deviation of white measurement noise on every angle (deg); 0 for none.
    q0 : tuple of float
        Initial pose (rad), at rest.
    q_ref : tuple of float
        Reference pose (rad), a step at t = 0.
    t_end : float
        Default duration (s).
    sensor_dropout : SensorDropoutFault or None
        Measurement frozen for a period (default none).
    stuck_actuator : StuckActuatorFault or None
        Actuator stuck at its limit for a period (default none).
    payload_change : PayloadChangeFault or None
        Payload changing during the run (default none; analytical plant only).
    reference : QuinticMove or SineWave or StepSequence or None
        A reference trajectory built from q0 and q_ref (default none: the step to q_ref).
    sensor_spike : SensorSpikeFault or None
        An offset on the measured angles for a moment (default none).
    plant_parameters : tuple of (str, float)
        Plant parameters replacing the benchmark's (names and SI units of
        :class:`~nnpid_cosim.plants.ArmParameters`; default none).
    """

    name: str
    description: str
    payload: float = 0.0
    disturbance: TorqueDisturbance | None = None
    noise_sigma_deg: float = 0.0
    q0: tuple[float, ...] = field(default=tuple(Q0_HANGING.tolist()))
    q_ref: tuple[float, ...] = field(default=tuple(Q_REF.tolist()))
    t_end: float = DURATION
    sensor_dropout: SensorDropoutFault | None = None
    stuck_actuator: StuckActuatorFault | None = None
    payload_change: PayloadChangeFault | None = None
    reference: QuinticMove | SineWave | StepSequence | None = None
    sensor_spike: SensorSpikeFault | None = None
    plant_parameters: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        check_payload(f"scenario {self.name!r}: payload", self.payload)
        if not (math.isfinite(self.noise_sigma_deg) and self.noise_sigma_deg >= 0):
            raise ValueError(
                f"scenario {self.name!r}: noise_sigma_deg must be >= 0 deg, "
                f"got {self.noise_sigma_deg}"
            )
        for label, pose in (("q0", self.q0), ("q_ref", self.q_ref)):
            if len(pose) != N_JOINTS or not all(math.isfinite(v) for v in pose):
                raise ValueError(
                    f"scenario {self.name!r}: {label} must be {N_JOINTS} finite angles (rad)"
                )
        for label, kind in (
            ("sensor_dropout", SensorDropoutFault),
            ("stuck_actuator", StuckActuatorFault),
            ("payload_change", PayloadChangeFault),
            ("reference", (QuinticMove, SineWave, StepSequence)),
            ("sensor_spike", SensorSpikeFault),
        ):
            value = getattr(self, label)
            if value is not None and not isinstance(value, kind):
                kinds = " or ".join(
                    k.__name__ for k in (kind if isinstance(kind, tuple) else (kind,))
                )
                raise ValueError(
                    f"scenario {self.name!r}: {label} must be a {kinds} or None, got {value!r}"
                )


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("no-load", "no load"),
        Scenario(
            "disturbance",
            "no load, -10 N m torque pulse on every joint at 2 s for 50 ms",
            disturbance=TorqueDisturbance(),
        ),
        Scenario("max-load", "maximum load, 2 kg payload", payload=2.0),
        Scenario("sensor-noise", "no load, 0.05 deg white measurement noise", noise_sigma_deg=0.05),
    )
}


def get_scenario(name: str | Scenario) -> Scenario:
    """Look a scenario up by name (a :class:`Scenario` is returned as it is)."""
    if isinstance(name, Scenario):
        return name
    from nnpid_cosim.experiments.tasks import TASKS

    if isinstance(name, str) and name in TASKS:
        return TASKS[name]
    try:
        return SCENARIOS[name]
    except (KeyError, TypeError):
        raise ValueError(
            choice_message("scenario", name, SCENARIOS) + f"; tasks: {', '.join(TASKS)}"
        ) from None


def noise_seed(seed: int) -> int:
    """The measurement-noise seed of a run: derived from the run's seed, independent of the
    controller's random stream (``SeedSequence([seed, 1])``)."""
    return int(np.random.SeedSequence([int(seed), 1]).generate_state(1)[0])


def with_overrides(scenario: str | Scenario, **changes: Any) -> Scenario:
    """A copy of a scenario with some fields changed (e.g. ``payload=1.0``)."""
    return replace(get_scenario(scenario), **changes)
