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

:data:`TASKS` holds them (5 s each); :func:`nnpid_cosim.experiments.scenarios.get_scenario` finds
them
by name like the paper's four. :data:`TUNING_TASKS` are the variants that settings are
tuned on (different targets, frequency, payload and timing, 3 s each, so that no evaluated
task is the one tuned on), with the paper's no-load step, all with 0.05 deg measurement
noise. :data:`TASK_METRICS` says which of
the tracking metrics apply to which scenario or task (NaN elsewhere).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from nnpid_cosim.blocks.references import QuinticMove, SineWave
from nnpid_cosim.experiments.scenarios import PayloadChangeFault, Scenario, TorqueDisturbance
from nnpid_cosim.plants import Q0_HANGING, Q_REF

__all__ = [
    "TASKS",
    "TUNING_TASKS",
    "TUNING_DURATION",
    "TUNING_NOISE_DEG",
    "TASK_METRICS",
    "TRACKING_METRICS",
    "EVENT_TIMES",
    "RECOVERY_AMPLITUDE",
    "tracking_metric_rows",
    "STEP_ONLY_METRICS",
    "NOT_APPLICABLE",
]


def _pose(values_deg: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(np.radians(values_deg).tolist())


_HANGING = tuple(Q0_HANGING.tolist())
_TARGET = tuple(Q_REF.tolist())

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
                 q0=_TARGET, payload_change=PayloadChangeFault(2.5, 2.0)),
    )
}  # fmt: skip

#: Length of every tuning run (s): each task's transient is over well before.
TUNING_DURATION: float = 3.0

#: Measurement noise of every tuning run (deg, white, seeded from the run's seed): the
#: sensor-noise scenario's level. Without it a noise-free 1 ms loop rewards any gain, however
#: high (a noise-free search ended at Kp 738 V/rad, Ki 3.7e4 V/(rad s) for the PID).
TUNING_NOISE_DEG: float = 0.05

#: The tuning set: the paper's no-load step and a held-out variant of each task, all with
#: the measurement noise :data:`TUNING_NOISE_DEG`.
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
}

#: the instant each rejection metric is measured from (s)
EVENT_TIMES: dict[str, float] = {
    "disturbance": TorqueDisturbance().start,
    "payload-change": TASKS["payload-change"].payload_change.time,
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
    return rows  # fmt: skip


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
}
