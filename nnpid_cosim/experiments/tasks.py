"""Tasks beyond the paper's scenarios, their tuning variants and the metrics that suit them.

The paper's step from the hanging pose to q_ref spends about 0.4 s of every controller's
response at the 5 V limit, so its step metrics say little about the control laws. These
tasks stay inside the drive's range (checked in the tests for the fixed-gain PIDs):

=================  ==================================================================  =====
task               what happens                                                        load
=================  ==================================================================  =====
``small-step``     from rest at the hanging pose q0, a 5 deg step on every joint       0 kg
``point-to-point`` a quintic rest-to-rest move q0 -> q_ref in 1 s                      0 kg
``sine-tracking``  from rest at q_ref, r = q_ref + 10 deg sin(2 pi 0.5 Hz t)           0 kg
``payload-change`` from rest at q_ref, holding q_ref; the payload jumps at 2.5 s       0->2
=================  ==================================================================  =====

Adaptation tasks (:data:`ADAPTATION_TASKS`, in :data:`TASKS`; for evaluation only, never tuned
on: each lies outside the tuning set's range of load, plant and events):

======================  =============================================================  =====
task                    what happens                                                   load
======================  =============================================================  =====
``payload-3kg``         the paper's step with 3 kg from the start (tuned on <= 2 kg)   3 kg
``parameter-mismatch``  the paper's step; motor constant -20 %, viscous friction x3,   0 kg
                        gear efficiency 0.8
``sensor-spike``        the paper's step; +10 deg on every measured angle for 20 ms    0 kg
                        at 2 s (the paper's "instantaneous noise at 2 s" read as a
                        measurement spike)
``repeated-steps``      five moves q0 -> q_ref -> q0 -> ..., 1.5 s each (7.5 s): the   0 kg
                        IAE of each move, ``iae_move1..5_deg_s``, is a learning curve
======================  =============================================================  =====

The mismatch task's three changes are exact (:func:`mismatch_parameters`): the motor's
figures give k' = 0.8 k and b' = 3 b_m at the same R, and the plant parameter
``gear_efficiency`` = 0.8 makes the torque at the joint 0.8 N k' i while the back-EMF stays
k' N qd (:mod:`nnpid_cosim.plants.arm`). The controllers are not told: the model-based
baselines keep their nominal model (``ArmParameters()``).

:data:`TASKS` holds them (5 s each); :func:`nnpid_cosim.experiments.scenarios.get_scenario` finds
them
by name like the paper's four. :data:`TUNING_TASKS` are the variants that settings are
tuned on (different targets, frequency, payload and timing, 3 s each, so that no evaluated
task is the one tuned on), with the paper's no-load step and its max-load and disturbance
scenarios on the tuning seeds, all with 0.05 deg measurement noise. :data:`TASK_METRICS`
says which of the tracking metrics apply to which scenario or task (NaN elsewhere).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from nnpid_cosim.blocks.references import QuinticMove, SineWave, StepSequence
from nnpid_cosim.experiments.scenario_records import (
    PayloadChangeFault,
    Scenario,
    SensorSpikeFault,
    TorqueDisturbance,
)
from nnpid_cosim.plants import Q0_HANGING, Q_REF, ArmParameters
from nnpid_cosim.plants.motor import MotorConstants, motor_constants, motor_figures

__all__ = [
    "TASKS",
    "ADAPTATION_TASKS",
    "REPEATED_STEPS",
    "mismatch_parameters",
    "TUNING_TASKS",
    "TUNING_DURATION",
    "TUNING_NOISE_DEG",
    "TASK_METRICS",
    "TRACKING_METRICS",
    "EVENT_TIMES",
    "RECOVERY_AMPLITUDE",
    "tracking_metric_rows",
    "run_rows",
    "move_iae_deg_s",
    "MOVE_METRICS",
    "STEP_ONLY_METRICS",
    "NOT_APPLICABLE",
]


def _pose(values_deg: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(np.radians(values_deg).tolist())


_HANGING = tuple(Q0_HANGING.tolist())
_TARGET = tuple(Q_REF.tolist())


def mismatch_parameters(
    motor_constant: float = 0.8, viscous_friction: float = 3.0, gear_efficiency: float = 0.8
) -> tuple[tuple[str, float], ...]:
    """Plant parameters of a motor whose constant and viscous friction differ from the
    benchmark's, behind a lossy gear.

    The motor's constants k (N m/A), R (ohm), b_m (N m s/rad) follow from its figures
    (:mod:`nnpid_cosim.plants.motor`); this inverts that: with :math:`k' = a k`,
    :math:`R' = R`, :math:`b' = c\\,b_m` the figures are :math:`T_s' = k' V / R`,
    :math:`\\omega_0' = V / (k' + R b'/k')` and :math:`I_0' = b' \\omega_0' / k'`.

    Parameters
    ----------
    motor_constant : float
        Factor a of the torque and back-EMF constant (dimensionless; 0.8: -20 %).
    viscous_friction : float
        Factor c of the motor's viscous friction (dimensionless).
    gear_efficiency : float
        The gear efficiency :math:`\\eta` (dimensionless, in (0, 1]; 0.8: the torque at the
        joint is :math:`0.8 N k' i`), passed through.

    Returns
    -------
    tuple of (name, value)
        ``no_load_speed`` (rad/s), ``stall_torque`` (N m), ``no_load_current`` (A),
        ``gear_efficiency`` (1), for
        :class:`~nnpid_cosim.experiments.scenarios.Scenario`'s ``plant_parameters``.
    """
    p = ArmParameters()
    c = motor_constants(p.supply_voltage, p.no_load_speed, p.stall_torque, p.no_load_current,
                        p.armature_inductance, p.rotor_inertia)  # fmt: skip
    changed = MotorConstants(motor_constant * c.torque_constant, c.resistance,
                             viscous_friction * c.viscous_friction, c.inductance,
                             c.rotor_inertia)  # fmt: skip
    f = motor_figures(changed, p.supply_voltage)
    figures = tuple((k, float(f[k])) for k in ("no_load_speed", "stall_torque", "no_load_current"))
    return (*figures, ("gear_efficiency", float(gear_efficiency)))


#: The payload change of ``payload-change`` and the spike of ``sensor-spike``.
_PAYLOAD_CHANGE = PayloadChangeFault(2.5, 2.0)
_SPIKE = SensorSpikeFault(2.0, 0.02, 10.0)

#: The moves of the repeated-steps task.
REPEATED_STEPS = StepSequence(hold=1.5, moves=5)

#: The adaptation tasks (module docstring): evaluation only, never tuned on.
ADAPTATION_TASKS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("payload-3kg", "the paper's step with a 3 kg payload from the start",
                 payload=3.0),
        Scenario("parameter-mismatch", "the paper's step; motor constant -20 %, viscous "
                 "friction x3, gear efficiency 0.8", plant_parameters=mismatch_parameters()),
        Scenario("sensor-spike", "the paper's step; +10 deg on every measured angle for 20 ms "
                 "at 2 s", sensor_spike=_SPIKE),
        Scenario("repeated-steps", "five moves hanging -> q_ref -> hanging ..., 1.5 s each",
                 reference=REPEATED_STEPS, t_end=REPEATED_STEPS.hold * REPEATED_STEPS.moves),
    )
}  # fmt: skip

#: The tasks beyond the paper, evaluated like the scenarios (5 s, seeds 100-119).
TASKS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("small-step", "no load, 5 deg step on every joint from rest, hanging",
                 q_ref=tuple((Q0_HANGING + np.radians(5.0)).tolist())),
        Scenario("point-to-point", "no load, quintic move from hanging to q_ref in 1 s",
                 reference=QuinticMove(duration=1.0)),
        Scenario("sine-tracking", "no load, 10 deg 0.5 Hz sine about q_ref from rest there",
                 q0=_TARGET, reference=SineWave(10.0, 0.5)),
        Scenario("payload-change", "holding q_ref from rest there, payload 0 -> 2 kg at 2.5 s",
                 q0=_TARGET, payload_change=_PAYLOAD_CHANGE),
    )
} | ADAPTATION_TASKS  # fmt: skip

#: Length of every tuning run (s): each task's transient is over well before.
TUNING_DURATION: float = 3.0

#: Measurement noise of every tuning run (deg, white, seeded from the run's seed): the
#: sensor-noise scenario's level. Without it a noise-free 1 ms loop rewards any gain, however
#: high (a noise-free search ended at Kp 738 V/rad, Ki 3.7e4 V/(rad s) for the PID).
TUNING_NOISE_DEG: float = 0.05

#: The tuning set: the paper's no-load step, a held-out variant of each task and the
#: max-load and disturbance scenarios, all 3 s with the measurement noise
#: :data:`TUNING_NOISE_DEG`, run on the tuning seeds 0-4 (never the evaluation seeds).
TUNING_TASKS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("no-load-tune", "no load, the paper's step (3 s)", t_end=TUNING_DURATION,
                 noise_sigma_deg=TUNING_NOISE_DEG),
        Scenario("small-step-tune", "no load, -5 deg step on every joint from rest, hanging",
                 q_ref=tuple((Q0_HANGING - np.radians(5.0)).tolist()), t_end=TUNING_DURATION,
                 noise_sigma_deg=TUNING_NOISE_DEG),
        Scenario("point-to-point-tune", "no load, quintic hanging -> [-30,-45,45,-30] deg in 1 s",
                 q_ref=_pose((-30.0, -45.0, 45.0, -30.0)), reference=QuinticMove(duration=1.0),
                 t_end=TUNING_DURATION,
                 noise_sigma_deg=TUNING_NOISE_DEG),
        Scenario("sine-tracking-tune", "no load, 10 deg 0.7 Hz sine about q_ref from rest there",
                 q0=_TARGET, reference=SineWave(10.0, 0.7), t_end=TUNING_DURATION,
                 noise_sigma_deg=TUNING_NOISE_DEG),
        Scenario("payload-change-tune", "holding q_ref, payload 0 -> 1.5 kg at 1.5 s",
                 q0=_TARGET, payload_change=PayloadChangeFault(1.5, 1.5), t_end=TUNING_DURATION,
                 noise_sigma_deg=TUNING_NOISE_DEG),
        # the paper's own hard cases, on the tuning seeds (3 s: the pulse at 2 s and 1 s after)
        Scenario("max-load-tune", "maximum load (2 kg), the paper's step (3 s)", payload=2.0,
                 t_end=TUNING_DURATION, noise_sigma_deg=TUNING_NOISE_DEG),
        Scenario("disturbance-tune", "no load, the paper's step and its -10 N m pulse at 2 s",
                 disturbance=TorqueDisturbance(), t_end=TUNING_DURATION,
                 noise_sigma_deg=TUNING_NOISE_DEG),
    )
}  # fmt: skip

#: The tracking metrics (names and units) that the tasks add to the step metrics.
TRACKING_METRICS: tuple[str, ...] = (
    "rms_error_deg",
    "max_abs_error_deg",
    "peak_deviation_deg",
    "recovery_time_s",
    "tv_u_V",
    "rms_du_V",
)

_EFFORT = ("tv_u_V", "rms_du_V")
_TRACKING = ("rms_error_deg", "max_abs_error_deg", *_EFFORT)
_REJECTION = ("peak_deviation_deg", "recovery_time_s", *_EFFORT)

#: scenario or task -> the tracking metrics that apply (the others are NaN there); a
#: rejection metric is measured from the event (the torque pulse, the payload change) on.
TASK_METRICS: dict[str, tuple[str, ...]] = {
    "no-load": _EFFORT,
    "max-load": _EFFORT,
    "sensor-noise": _EFFORT,
    "disturbance": _REJECTION,
    "small-step": _TRACKING,
    "point-to-point": _TRACKING,
    "sine-tracking": _TRACKING,
    "payload-change": _REJECTION,
    "payload-3kg": _EFFORT,
    "parameter-mismatch": _EFFORT,
    "sensor-spike": _REJECTION,
    "repeated-steps": _EFFORT,
}

#: The repeated-steps task's per-move IAE columns (deg s).
MOVE_METRICS: tuple[str, ...] = tuple(f"iae_move{i}_deg_s" for i in range(1, 6))

#: the instant each rejection metric is measured from (s)
EVENT_TIMES: dict[str, float] = {
    "disturbance": TorqueDisturbance().start,
    "payload-change": _PAYLOAD_CHANGE.time,
    "sensor-spike": _SPIKE.start,
}

#: Reference amplitude of the 2 % recovery band per joint (rad): the benchmark's step
#: |q_ref - q0| (q0 hanging), the same band as the step's settling time, also for the
#: payload change, which starts at q_ref and has no step of its own.
RECOVERY_AMPLITUDE: tuple[float, ...] = tuple(np.abs(Q_REF - Q0_HANGING).tolist())


def tracking_metric_rows(
    scenario: str, time: Any, r: Any, q: Any, u: Any, *, tau_d: Any = None
) -> list[dict]:
    """The :data:`TRACKING_METRICS` of one run, one dict per joint, NaN where they do not apply.

    Parameters
    ----------
    scenario : str
        A scenario or task name (a key of :data:`TASK_METRICS`; others get all NaN).
    time : array_like (N,)
        Sample times (s).
    r, q : array_like (N, 4)
        Reference and joint angles (rad).
    u : array_like (N, 4)
        Commands (V).
    tau_d : array_like (N, 4), optional
        External torques (N m); the first nonzero sample is the disturbance's instant (a
        sweep may move the pulse), else :data:`EVENT_TIMES` holds it.

    Errors are measured over the whole run; ``peak_deviation_deg`` and ``recovery_time_s``
    from the event on, in the band 2 % of :data:`RECOVERY_AMPLITUDE` (NaN when the run ends
    before the event).
    """
    from nnpid_cosim.analysis.tracking import tracking_row_deg

    applies = TASK_METRICS.get(scenario, ())
    t_event = EVENT_TIMES.get(scenario)
    time, r, q, u = (np.asarray(a, dtype=float) for a in (time, r, q, u))
    if t_event is not None and tau_d is not None:
        pushed = np.flatnonzero(np.any(np.asarray(tau_d) != 0, axis=1))
        t_event = float(time[pushed[0]]) if pushed.size else t_event
    if t_event is not None and (len(time) == 0 or t_event > time[-1]):
        t_event = None  # the run ends before the event: the rejection metrics are NaN
    rows = []
    for j in range(q.shape[1]):
        row = tracking_row_deg(
            time,
            q[:, j],
            r[:, j],
            u[:, j],
            t_event=t_event,
            amplitude=RECOVERY_AMPLITUDE[j] if t_event is not None else None,
        )
        rows.append({k: (float(v) if k in applies else math.nan) for k, v in row.items()})
    moves = move_iae_deg_s(time, r, q) if scenario == "repeated-steps" else None
    for j, row in enumerate(rows):
        row.update({m: (math.nan if moves is None else moves[i][j])
                    for i, m in enumerate(MOVE_METRICS)})  # fmt: skip
    return rows


def run_rows(run: Any) -> list[dict[str, Any]]:
    """The four per-joint rows of one closed-loop run: ``joint``, the metrics, ``diverged``.

    ``run`` is a :class:`~nnpid_cosim.experiments.scenarios.ScenarioRun` (``time`` s, ``r``,
    ``q`` rad, ``u`` V, ``diverged``, its ``scenario`` name): the rows of
    :func:`nnpid_cosim.analysis.registry.metric_rows`, with the tracking metrics of the
    run's task (:func:`tracking_metric_rows`, :data:`TASK_METRICS`) and NaN in the columns
    that do not suit it (:data:`NOT_APPLICABLE`).
    """
    from functools import partial

    from nnpid_cosim.analysis.registry import metric_rows

    scenario = getattr(run, "scenario", None) or ""  # a run of no scenario: no task metrics
    tracking = partial(tracking_metric_rows, scenario)
    return metric_rows(run, tracking, NOT_APPLICABLE.get(scenario, ()))


def move_iae_deg_s(
    time: Any, r: Any, q: Any, steps: StepSequence = REPEATED_STEPS
) -> list[list[float]]:
    """The IAE of each move of a step sequence, per joint (deg s).

    :math:`\\mathrm{IAE}_i = \\int_{(i-1)T}^{iT} |r - q|\\,dt` (trapezoidal rule over the
    samples in the move's window, T the hold time), NaN for a move the run does not cover to
    its end.

    Parameters
    ----------
    time : array_like (N,)
        Sample times (s).
    r, q : array_like (N, J)
        Reference and joint angles (rad).
    steps : StepSequence
        The moves (default :data:`REPEATED_STEPS`).

    Returns
    -------
    list of list of float
        ``[move][joint]``, ``steps.moves`` x J.
    """
    t = np.asarray(time, dtype=float)
    err = np.degrees(np.abs(np.asarray(r, dtype=float) - np.asarray(q, dtype=float)))
    tol = 1e-9 * max(1.0, float(t[-1])) if t.size else 0.0
    out = []
    for i in range(steps.moves):
        lo, hi = i * steps.hold, (i + 1) * steps.hold
        if t.size < 2 or t[-1] < hi - tol - (t[1] - t[0]):
            out.append([math.nan] * err.shape[1])
            continue
        inside = (t >= lo - tol) & (t < hi - tol)
        tw, ew = t[inside], err[inside]
        out.append([float(np.trapezoid(ew[:, j], tw)) for j in range(err.shape[1])])
    return out


#: The step columns that only mean something for a step (NaN for a sine or a hold task).
STEP_ONLY_METRICS: tuple[str, ...] = (
    "e_ss_deg",
    "peak_time_s",
    "settling_time_s",
    "overshoot_pct",
    "rise_time_s",
)

#: Step columns that do not apply to a task (NaN there): the step-only ones for a task that
#: is not a step, and the IAE to the final target for the sine (its target moves).
NOT_APPLICABLE: dict[str, tuple[str, ...]] = {
    "sine-tracking": (*STEP_ONLY_METRICS, "iae_deg_s"),
    "payload-change": STEP_ONLY_METRICS,
    "repeated-steps": (*STEP_ONLY_METRICS, "iae_deg_s"),
}
